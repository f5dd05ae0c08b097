"""rl-zoo3 hyperparameter files read as data: a safe parser, never ``eval``.

The files are YAML (``yaml.safe_load``) in rl-zoo3's layout (sections keyed by the
environment id ``rovtune/FuzzyPidTuning-v0`` or ``default``). rl-zoo3 writes some values as
Python expressions in strings (``policy_kwargs: "dict(net_arch=[64, 64])"``,
``normalize: "dict(norm_obs=True)"``) and ``eval``s them; here they are parsed with
:func:`ast.parse` and only this grammar is accepted:

* literals: numbers (with a leading ``-``), strings, ``True``/``False``/``None``, lists,
  tuples and ``{...}`` dicts of these;
* ``dict(key=value, ...)`` with keyword arguments only;
* names of whitelisted classes, bare or prefixed by ``nn.``, ``th.nn.`` or ``torch.nn.``
  (activations :data:`rovtune.model_io.ACTIVATIONS`) or ``th.optim.``/``torch.optim.``
  (optimisers :data:`rovtune.model_io.OPTIMIZERS`), as the value of ``activation_fn`` or
  ``optimizer_class``.

Anything else (calls, attribute access, operators, comprehensions, ...) raises
:class:`rovtune.ConfigError` naming the key. Schedules: ``lin_<number>`` strings become
rl-zoo3's own ``SimpleLinearSchedule`` (via ``ExperimentManager._preprocess_schedules``,
which does not ``eval``).

The default files ship inside the package (:func:`rovtune.zoo.hyperparams_file`).
"""

from __future__ import annotations

import ast
import copy
import os
import re
from pathlib import Path
from typing import Any

import yaml

import rovtune
from rovtune import zoo

#: Gymnasium id the hyperparameter files are keyed by (rl-zoo3 layout).
ENV_ID = "rovtune/FuzzyPidTuning-v0"
#: Keys whose string values are parsed as Python literals / ``dict(...)``.
EXPRESSION_KEYS = ("policy_kwargs", "normalize", "replay_buffer_kwargs")
#: Keys holding a schedule (``lin_<number>``) or a number.
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")

_CLASS_PREFIXES = {
    "activation_fn": ("", "nn.", "th.nn.", "torch.nn."),
    "optimizer_class": ("", "optim.", "th.optim.", "torch.optim."),
}
_SCHEDULE = re.compile(r"^lin_([0-9.eE+\-]+)$")


def _err(key: str, msg: str) -> rovtune.ConfigError:
    return rovtune.ConfigError(f"hyperparams: {key}: {msg}")


def _dotted(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


def _class_value(node: ast.AST, key: str, name_key: str) -> Any:
    from rovtune import model_io

    name = _dotted(node)
    prefixes = _CLASS_PREFIXES.get(name_key)
    if name is None or prefixes is None:
        return None
    for prefix in prefixes:
        if name.startswith(prefix) and "." not in name[len(prefix):]:
            short = name[len(prefix):]
            try:
                return model_io.class_by_name(name_key, short)
            except model_io.ModelFormatError as e:
                raise _err(key, str(e)) from None
    from rovtune.model_io import CLASS_KWARGS

    raise _err(key, f"{name!r} is not an accepted name for {name_key} "
               f"(accepted: {', '.join(CLASS_KWARGS[name_key])}, optionally prefixed by {', '.join(prefixes[1:])})")


def _convert(node: ast.AST, key: str, name_key: str | None = None) -> Any:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool, type(None))):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)) \
            and isinstance(node.operand, ast.Constant) and isinstance(node.operand.value, (int, float)) \
            and not isinstance(node.operand.value, bool):
        return -node.operand.value if isinstance(node.op, ast.USub) else node.operand.value
    if isinstance(node, ast.List):
        return [_convert(e, key, name_key) for e in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(_convert(e, key, name_key) for e in node.elts)
    if isinstance(node, ast.Dict):
        out = {}
        for k, v in zip(node.keys, node.values):
            if k is None:
                raise _err(key, "'**' unpacking is not allowed")
            kk = _convert(k, key)
            out[kk] = _convert(v, key, kk if isinstance(kk, str) else None)
        return out
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args or any(kw.arg is None for kw in node.keywords):
            raise _err(key, "dict(...) takes keyword arguments only")
        return {kw.arg: _convert(kw.value, key, kw.arg) for kw in node.keywords}
    if isinstance(node, (ast.Name, ast.Attribute)) and name_key in _CLASS_PREFIXES:
        value = _class_value(node, key, name_key)
        if value is not None:
            return value
    what = _dotted(node) or type(node).__name__
    raise _err(key, f"{what!r} is not allowed (accepted: literals, dict(...), and activation/optimizer "
               "class names as activation_fn/optimizer_class); hyperparameter files are data, never code")


def parse_expression(text: str, key: str) -> Any:
    """The value of an rl-zoo3 expression string, by the grammar of the module docstring."""
    try:
        tree = ast.parse(str(text).strip(), mode="eval")
    except SyntaxError:
        raise _err(key, f"not a valid expression: {text!r}") from None
    return _convert(tree.body, key)


def hyperparams_path(algo: str, path: str | os.PathLike[str] | None) -> Path:
    """The YAML file to read: ``path``; a bare name such as ``ppo_extended`` that is not a
    file here: the package's ``ppo_extended.yml``; no ``path``: the package's ``{algo}.yml``."""
    if path is None:
        return zoo.hyperparams_file(algo)
    p = Path(path)
    if not p.exists() and zoo.is_name(str(path)) and zoo.hyperparams_file(str(path)).is_file():
        return zoo.hyperparams_file(str(path))
    return p


def load_hyperparams(algo: str, path: str | os.PathLike[str] | None = None) -> tuple[dict[str, Any], str]:
    """The hyperparameter section for :data:`ENV_ID` (or ``default``) and the file it came
    from; expression strings (:data:`EXPRESSION_KEYS`) stay strings (see :func:`parse_section`)."""
    file = hyperparams_path(algo, path)
    if not file.is_file():
        raise rovtune.ConfigError(f"hyperparams: file {str(file)!r} does not exist")
    try:
        data = yaml.safe_load(file.read_bytes()) or {}
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise rovtune.ConfigError(f"hyperparams: {file}: invalid YAML"
                                  + (f" (line {mark.line + 1})" if mark else "")) from None
    if not isinstance(data, dict):
        raise rovtune.ConfigError(f"hyperparams: {file}: expected a mapping of env ids")
    section = data.get(ENV_ID, data.get("default"))
    if not isinstance(section, dict):
        raise rovtune.ConfigError(f"hyperparams: {file}: no section {ENV_ID!r} (or 'default')")
    return copy.deepcopy(section), str(file.resolve())


def parse_section(section: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``section`` with expression strings parsed and ``lin_`` schedules built."""
    hp = copy.deepcopy(section)
    for key in EXPRESSION_KEYS:
        if isinstance(hp.get(key), str):
            hp[key] = parse_expression(hp[key], key)
    for key in SCHEDULE_KEYS:
        value = hp.get(key)
        if isinstance(value, str):
            m = _SCHEDULE.match(value.strip())
            if not m:
                raise _err(key, f"unknown schedule {value!r} (accepted: a number or lin_<number>)")
            try:
                float(m.group(1))
            except ValueError:
                raise _err(key, f"unknown schedule {value!r} (accepted: a number or lin_<number>)") from None
    try:
        from rl_zoo3.exp_manager import ExperimentManager
    except ImportError:  # pragma: no cover - rl_zoo3 is part of the agents extra
        ExperimentManager = None  # noqa: N806
    lin = {k: hp[k] for k in SCHEDULE_KEYS if isinstance(hp.get(k), str)}
    if lin:
        if ExperimentManager is None:
            raise rovtune.ConfigError('hyperparams: lin_ schedules need rl_zoo3 (pip install "rovtune[agents]")')
        hp.update(ExperimentManager._preprocess_schedules(lin))
    return hp
