"""Trained models as data: save and load a stable-baselines3 policy without pickle.

A *safe model folder* holds everything a trained tuner needs to act, in formats whose
loading cannot run code:

``policy.pt``
    the policy network's ``state_dict`` (``torch.save``), read with
    ``torch.load(..., weights_only=True)``;
``model.json``
    the architecture: algorithm, SB3 policy class (a whitelisted name), ``policy_kwargs``
    (``net_arch``, ``activation_fn`` by name from :data:`ACTIVATIONS`, ...), the observation
    and action spaces, the step count;
``normalization.json`` (optional)
    the ``VecNormalize`` statistics: observation mean/var/count, return mean/var/count,
    ``clip_obs``, ``clip_reward``, ``epsilon``, ``gamma``, ``norm_obs``, ``norm_reward``
    (floats written with ``repr`` precision, so they round-trip exactly);
``optimizer.pt`` (optional)
    the optimiser's ``state_dict`` (for ``rovtune train --resume``), read with
    ``weights_only=True``;
``config.yaml``
    the run's configuration (``rovtune train``), read with ``yaml.safe_load``.

The policy is rebuilt from ``model.json`` (class and keyword arguments from whitelists) and
its weights loaded into it: :meth:`BasePolicy.predict` then gives the same actions as the
SB3 model it was saved from, bit for bit.

Pickled SB3 files (``model.zip``, whose ``data`` entry holds cloudpickled objects, and
``vecnormalize.pkl``) are loaded only by :func:`load_trusted`, which callers reach only with an
explicit ``trust=True`` / ``--trust-model``; it warns with :class:`TrustedModelWarning`.
See docs/security.md.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from rovtune.features import FeatureSpec, FeatureSpecError
from rovtune.outputs import load_json, write_atomic

#: Format tag written to ``model.json``.
FORMAT = "rovtune-sb3-model/1"
POLICY_FILE = "policy.pt"
MODEL_FILE = "model.json"
NORM_FILE = "normalization.json"
OPTIMIZER_FILE = "optimizer.pt"
CONFIG_FILE = "config.yaml"

#: Activation functions accepted by name (``torch.nn`` classes).
ACTIVATIONS = ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU", "Sigmoid", "Softplus", "SELU", "Mish")
#: Optimisers accepted by name (``torch.optim`` classes).
OPTIMIZERS = ("Adam", "AdamW", "RMSprop", "SGD")
#: Feature extractors accepted by name (``stable_baselines3.common.torch_layers``).
EXTRACTORS = ("FlattenExtractor",)
#: SB3 policy classes accepted by name.
POLICY_CLASSES = ("ActorCriticPolicy", "SACPolicy", "TD3Policy", "RecurrentActorCriticPolicy")
#: ``policy_kwargs`` entries that name a class, and the whitelist each is drawn from.
CLASS_KWARGS = {"activation_fn": ACTIVATIONS, "optimizer_class": OPTIMIZERS,
                "features_extractor_class": EXTRACTORS}


class ModelFormatError(ValueError):
    """A model folder or file is missing, corrupt or not loadable safely; the message names
    the file (never its contents)."""


class UntrustedModelError(ModelFormatError):
    """The model exists only as pickles (``model.zip``, ``vecnormalize.pkl``) and loading it
    was not explicitly trusted."""


class TrustedModelWarning(UserWarning):
    """A pickled model is being loaded because the caller trusted it (it can run code)."""


# ---------------------------------------------------------------------------- names


def class_by_name(key: str, name: str) -> type:
    """The class named ``name`` for the ``policy_kwargs`` entry ``key`` (whitelists only)."""
    allowed = CLASS_KWARGS.get(key)
    short = str(name).rsplit(".", 1)[-1]
    if allowed is None or short not in allowed:
        raise ModelFormatError(
            f"{key}: {name!r} is not an accepted name (accepted: {', '.join(allowed or ())})")
    if key == "activation_fn":
        import torch.nn

        return getattr(torch.nn, short)
    if key == "optimizer_class":
        import torch.optim

        return getattr(torch.optim, short)
    from stable_baselines3.common import torch_layers

    return getattr(torch_layers, short)


def _policy_class(name: str) -> type:
    if name == "ActorCriticPolicy":
        from stable_baselines3.common.policies import ActorCriticPolicy

        return ActorCriticPolicy
    if name == "SACPolicy":
        from stable_baselines3.sac.policies import SACPolicy

        return SACPolicy
    if name == "TD3Policy":
        from stable_baselines3.td3.policies import TD3Policy

        return TD3Policy
    if name == "RecurrentActorCriticPolicy":  # sb3-contrib's RecurrentPPO (MlpLstmPolicy)
        try:
            from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
        except ImportError:
            raise ModelFormatError(f"{MODEL_FILE}: policy_class {name!r} needs sb3-contrib "
                                   "(pip install sb3-contrib)") from None
        return RecurrentActorCriticPolicy
    raise ModelFormatError(f"{MODEL_FILE}: policy_class {name!r} is not one of {list(POLICY_CLASSES)}")


def _kwargs_to_json(kwargs: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in kwargs.items():
        if k in CLASS_KWARGS:
            name = getattr(v, "__name__", str(v))
            class_by_name(k, name)  # refuse to write what cannot be read back
            out[k] = name
        elif isinstance(v, (bool, int, float, str, type(None), list, tuple, dict)):
            out[k] = _plain(v, k)
        else:
            raise ModelFormatError(f"policy_kwargs: {k} = {v!r} cannot be stored as data")
    return out


def _plain(v: Any, key: str) -> Any:
    if isinstance(v, dict):
        return {str(a): _plain(b, key) for a, b in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(b, key) for b in v]
    if isinstance(v, (bool, int, str, type(None))):
        return v
    if isinstance(v, float):
        return v
    raise ModelFormatError(f"policy_kwargs: {key} holds {type(v).__name__}, not data")


def _kwargs_from_json(kwargs: Any) -> dict[str, Any]:
    if not isinstance(kwargs, dict):
        raise ModelFormatError("policy_kwargs must be a mapping")
    out = dict(kwargs)
    for k in CLASS_KWARGS:
        if k in out:
            out[k] = class_by_name(k, out[k])
    if isinstance(out.get("net_arch"), dict):
        out["net_arch"] = {k: list(v) for k, v in out["net_arch"].items()}
    return out


def _float_list(a) -> list:
    return [_enc(float(x)) for x in np.asarray(a, dtype=np.float64).reshape(-1)]


def _enc(x: float) -> Any:
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf" if x < 0 else "nan")


def _dec_array(v: Any, field: str, shape=None) -> np.ndarray:
    if not isinstance(v, list):
        raise ModelFormatError(f"{field}: expected a list of numbers")
    try:
        a = np.array([float(x) for x in v], dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelFormatError(f"{field}: expected a list of numbers") from None
    if shape is not None:
        if a.size != int(np.prod(shape)):
            raise ModelFormatError(f"{field}: expected {int(np.prod(shape))} numbers, got {a.size}")
        a = a.reshape(shape)
    return a


def _space_to_json(space) -> dict[str, Any]:
    from gymnasium import spaces

    if not isinstance(space, spaces.Box):
        raise ModelFormatError(f"only Box spaces can be stored, got {type(space).__name__}")
    return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
            "low": _float_list(space.low), "high": _float_list(space.high)}


def _space_from_json(d: Any, field: str):
    from gymnasium import spaces

    if not isinstance(d, dict) or d.get("type") != "Box":
        raise ModelFormatError(f"{MODEL_FILE}: {field} must be a Box space")
    try:
        shape = tuple(int(s) for s in d["shape"])
        dtype = np.dtype(str(d.get("dtype", "float32")))
    except (KeyError, TypeError, ValueError):
        raise ModelFormatError(f"{MODEL_FILE}: {field}: bad shape or dtype") from None
    if dtype.kind != "f":
        raise ModelFormatError(f"{MODEL_FILE}: {field}: dtype must be a float type")
    low = _dec_array(d.get("low"), f"{MODEL_FILE}: {field}.low", shape)
    high = _dec_array(d.get("high"), f"{MODEL_FILE}: {field}.high", shape)
    return spaces.Box(low.astype(dtype), high.astype(dtype), shape, dtype)


# ---------------------------------------------------------------------------- normalisation


class RunningStats:
    """Mean, variance and count of a ``VecNormalize`` running statistic (``obs_rms``)."""

    def __init__(self, mean, var, count: float):
        self.mean = np.asarray(mean, dtype=np.float64)
        self.var = np.asarray(var, dtype=np.float64)
        self.count = float(count)


class ObsNormalizer:
    """The inference half of ``VecNormalize``, rebuilt from ``normalization.json``:
    ``normalize_obs(obs) = clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)``
    as float32, exactly like SB3's. Carries the return statistics too (for resuming)."""

    def __init__(self, data: dict[str, Any], source: str = NORM_FILE):
        if not isinstance(data, dict):
            raise ModelFormatError(f"{source}: expected a JSON object")
        try:
            obs = data["obs_rms"]
            self.obs_rms = RunningStats(_dec_array(obs["mean"], f"{source}: obs_rms.mean"),
                                        _dec_array(obs["var"], f"{source}: obs_rms.var"), obs["count"])
            ret = data.get("ret_rms")
            self.ret_rms = None if ret is None else RunningStats(
                _dec_array(ret["mean"], f"{source}: ret_rms.mean"), _dec_array(ret["var"], f"{source}: ret_rms.var"),
                ret["count"])
            if self.ret_rms is not None and self.ret_rms.mean.size == 1:
                self.ret_rms.mean, self.ret_rms.var = self.ret_rms.mean.reshape(()), self.ret_rms.var.reshape(())
            self.clip_obs = float(data["clip_obs"])
            self.clip_reward = float(data.get("clip_reward", 10.0))
            self.epsilon = float(data["epsilon"])
            self.gamma = float(data.get("gamma", 0.99))
            self.norm_obs = bool(data.get("norm_obs", True))
            self.norm_reward = bool(data.get("norm_reward", False))
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, ModelFormatError):
                raise
            raise ModelFormatError(f"{source}: missing or bad field ({type(e).__name__}: {e})") from None
        if self.obs_rms.mean.shape != self.obs_rms.var.shape:
            raise ModelFormatError(f"{source}: obs_rms.mean and obs_rms.var differ in length")
        bad = [n for n, v in (("obs_rms.mean", self.obs_rms.mean), ("obs_rms.var", self.obs_rms.var),
                              ("clip_obs", self.clip_obs), ("epsilon", self.epsilon))
               if not np.isfinite(v).all()]
        if bad or (self.obs_rms.var < 0).any() or self.epsilon <= 0 or self.clip_obs <= 0:
            raise ModelFormatError(f"{source}: statistics must be finite, var >= 0, epsilon and clip_obs > 0"
                                   + (f" (bad: {', '.join(bad)})" if bad else ""))
        self.training = False

    def normalize_obs(self, obs):
        if not self.norm_obs:
            return np.asarray(obs)
        out = np.clip((np.asarray(obs) - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon),
                      -self.clip_obs, self.clip_obs)
        return out.astype(np.float32)


def normalization_to_json(vecnormalize) -> dict[str, Any]:
    """The statistics of a ``VecNormalize`` (or :class:`ObsNormalizer`) as a JSON object."""
    def rms(r):
        return None if r is None else {"mean": _float_list(r.mean), "var": _float_list(r.var),
                                       "count": float(r.count)}

    return {"obs_rms": rms(vecnormalize.obs_rms), "ret_rms": rms(getattr(vecnormalize, "ret_rms", None)),
            "clip_obs": float(vecnormalize.clip_obs), "clip_reward": float(getattr(vecnormalize, "clip_reward", 10.0)),
            "epsilon": float(vecnormalize.epsilon), "gamma": float(getattr(vecnormalize, "gamma", 0.99)),
            "norm_obs": bool(vecnormalize.norm_obs), "norm_reward": bool(getattr(vecnormalize, "norm_reward", False))}


def restore_vecnormalize(vecnormalize, norm: ObsNormalizer) -> None:
    """Copy saved statistics into a live ``VecNormalize`` (to resume training)."""
    vecnormalize.obs_rms.mean = norm.obs_rms.mean.copy()
    vecnormalize.obs_rms.var = norm.obs_rms.var.copy()
    vecnormalize.obs_rms.count = norm.obs_rms.count
    if norm.ret_rms is not None:
        vecnormalize.ret_rms.mean = norm.ret_rms.mean.copy()
        vecnormalize.ret_rms.var = norm.ret_rms.var.copy()
        vecnormalize.ret_rms.count = norm.ret_rms.count
    vecnormalize.clip_obs, vecnormalize.clip_reward = norm.clip_obs, norm.clip_reward
    vecnormalize.epsilon, vecnormalize.gamma = norm.epsilon, norm.gamma


# ---------------------------------------------------------------------------- save / load


def save_safe(model, vecnormalize, folder: str | os.PathLike, *, algo: str, optimizer: bool = True,
              features: dict[str, Any] | None = None) -> Path:
    """Write ``model`` (an SB3 algorithm) and its ``VecNormalize`` (or ``None``) to
    ``folder`` in the safe format; returns the folder. ``features`` (a
    :class:`rovtune.features.FeatureSpec` as JSON) records inputs other than the plain
    observation (a window of past observations, the privileged block)."""
    import io

    import stable_baselines3
    import torch

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    policy = model.policy
    cls = type(policy).__name__
    if cls not in POLICY_CLASSES:
        raise ModelFormatError(f"cannot store policy class {cls} (storable: {list(POLICY_CLASSES)})")
    kwargs = dict(getattr(model, "policy_kwargs", {}) or {})
    if cls in ("ActorCriticPolicy", "RecurrentActorCriticPolicy"):
        kwargs.setdefault("use_sde", bool(getattr(model, "use_sde", False)))
    meta = {
        "format": FORMAT,
        "algo": str(algo).lower(),
        "policy_class": cls,
        "policy_kwargs": _kwargs_to_json(kwargs),
        "observation_space": _space_to_json(model.observation_space),
        "action_space": _space_to_json(model.action_space),
        "num_timesteps": int(getattr(model, "num_timesteps", 0)),
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
    }
    if features is not None:
        spec = FeatureSpec.from_json(features)
        if not spec.plain:
            meta["features"] = spec.to_json()
    buf = io.BytesIO()
    torch.save({k: v.detach().cpu() for k, v in policy.state_dict().items()}, buf)
    write_atomic(folder / POLICY_FILE, buf.getvalue())
    if optimizer:
        buf = io.BytesIO()
        torch.save(training_state(model), buf)
        write_atomic(folder / OPTIMIZER_FILE, buf.getvalue())
    elif (folder / OPTIMIZER_FILE).exists():
        (folder / OPTIMIZER_FILE).unlink()
    if vecnormalize is not None:
        write_atomic(folder / NORM_FILE, (json.dumps(normalization_to_json(vecnormalize), indent=1) + "\n").encode())
    elif (folder / NORM_FILE).exists():
        (folder / NORM_FILE).unlink()
    write_atomic(folder / MODEL_FILE, (json.dumps(meta, indent=1) + "\n").encode())
    return folder


def is_safe_folder(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` holds a safe model (``model.json`` and ``policy.pt``)."""
    f = Path(folder)
    return f.is_dir() and (f / MODEL_FILE).is_file() and (f / POLICY_FILE).is_file()


def read_model_json(folder: str | os.PathLike) -> dict[str, Any]:
    path = Path(folder) / MODEL_FILE
    try:
        meta = load_json(path, ModelFormatError)
    except FileNotFoundError as e:
        raise ModelFormatError(f"cannot read {path}: {e.strerror}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelFormatError(f"{path}: not a rovtune model description (format must be {FORMAT!r})")
    return meta


def feature_spec(meta: dict[str, Any], folder: str | os.PathLike):
    """The :class:`rovtune.features.FeatureSpec` of a ``model.json`` (plain if absent);
    :class:`ModelFormatError` naming the file for a bad entry."""
    try:
        return FeatureSpec.from_json(meta.get("features"))
    except FeatureSpecError as e:
        raise ModelFormatError(f"{Path(folder) / MODEL_FILE}: {e}") from None


def load_normalization(folder: str | os.PathLike) -> ObsNormalizer | None:
    """The saved statistics of a safe folder, or ``None`` if it has none."""
    path = Path(folder) / NORM_FILE
    if not path.exists():
        return None
    try:
        data = load_json(path, ModelFormatError)
    except FileNotFoundError as e:
        raise ModelFormatError(f"cannot read {path}: {e.strerror}") from None
    return ObsNormalizer(data, str(path))


def _torch_load(path: Path):
    import pickle

    import torch

    try:
        return torch.load(str(path), map_location="cpu", weights_only=True)
    except OSError as e:
        raise ModelFormatError(f"cannot read {path}: {e.strerror}") from None
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as e:
        first = str(e).strip().splitlines()[0][:200] if str(e).strip() else type(e).__name__
        raise ModelFormatError(f"{path}: not a weights-only torch file ({first})") from None


def load_safe(folder: str | os.PathLike):
    """``(policy, normalizer_or_None, meta)`` from a safe folder, without unpickling.

    ``policy`` is the rebuilt SB3 policy (``policy.predict(obs, deterministic=True)``) in
    evaluation mode on the CPU."""
    folder = Path(folder)
    meta = read_model_json(folder)
    cls = _policy_class(str(meta.get("policy_class")))
    if not isinstance(meta.get("policy_kwargs", {}), dict):
        raise ModelFormatError(f"{folder / MODEL_FILE}: policy_kwargs must be a mapping")
    try:
        kwargs = _kwargs_from_json(meta.get("policy_kwargs", {}))
    except ModelFormatError as e:
        raise ModelFormatError(f"{folder / MODEL_FILE}: policy_kwargs.{e}") from None
    obs_space = _space_from_json(meta.get("observation_space"), "observation_space")
    act_space = _space_from_json(meta.get("action_space"), "action_space")
    state = _torch_load(folder / POLICY_FILE)
    if not isinstance(state, dict):
        raise ModelFormatError(f"{folder / POLICY_FILE}: expected a state dict")
    try:
        policy = cls(obs_space, act_space, _zero_lr, **kwargs)
    except (TypeError, ValueError, KeyError, AssertionError, AttributeError, RuntimeError) as e:
        first = str(e).strip().splitlines()[0][:200] if str(e).strip() else type(e).__name__
        raise ModelFormatError(f"{folder / MODEL_FILE}: cannot build {cls.__name__} from policy_kwargs ({first})") from None
    try:
        policy.load_state_dict(state, strict=True)
    except RuntimeError as e:
        first = str(e).strip().splitlines()[0][:200]
        raise ModelFormatError(f"{folder / POLICY_FILE}: weights do not fit {MODEL_FILE} ({first})") from None
    policy.set_training_mode(False)
    norm = load_normalization(folder)
    if norm is not None and norm.norm_obs and norm.obs_rms.mean.shape != obs_space.shape:
        raise ModelFormatError(f"{folder / NORM_FILE}: statistics for {norm.obs_rms.mean.shape[0]} observations, "
                               f"the model takes {obs_space.shape}")
    return policy, norm, meta


def training_state(model) -> dict[str, Any]:
    """What an SB3 algorithm needs besides the policy weights to continue training: the
    state dicts of its optimisers (``get_parameters()`` but ``policy``) and its extra torch
    variables (SAC's ``log_ent_coef``), as tensors and plain values only."""
    params = {k: v for k, v in model.get_parameters().items() if k != "policy"}
    _, variables = model._get_torch_save_params()
    tensors = {}
    for name in variables or []:
        obj = model
        for part in name.split("."):
            obj = getattr(obj, part, None)
        if obj is not None:
            tensors[name] = obj.detach().cpu()
    return {"parameters": params, "variables": tensors}


def restore_training(model, folder: str | os.PathLike) -> None:
    """Load a safe folder's weights, optimiser states and torch variables into ``model``
    (an SB3 algorithm built with the same architecture) and its step counter."""
    from stable_baselines3.common.save_util import recursive_setattr

    folder = Path(folder)
    meta = read_model_json(folder)
    state = _torch_load(folder / POLICY_FILE)
    params: dict[str, Any] = {"policy": state}
    extra = _torch_load(folder / OPTIMIZER_FILE) if (folder / OPTIMIZER_FILE).is_file() else None
    if isinstance(extra, dict):
        params.update(extra.get("parameters") or {})
    try:
        model.set_parameters(params, exact_match=False, device="cpu")
    except (RuntimeError, ValueError, KeyError) as e:
        first = str(e).strip().splitlines()[0][:200] if str(e).strip() else type(e).__name__
        raise ModelFormatError(f"{folder}: does not fit the configured model ({first})") from None
    if isinstance(extra, dict):
        for name, tensor in (extra.get("variables") or {}).items():
            recursive_setattr(model, f"{name}.data", tensor.data)
    model.num_timesteps = int(meta.get("num_timesteps", 0))


SAFE_FILES = (POLICY_FILE, MODEL_FILE, NORM_FILE, OPTIMIZER_FILE)


def copy_safe(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Copy the model files of safe folder ``src`` to ``dst`` (removing those ``src`` lacks)."""
    import shutil

    src, dst = Path(src), Path(dst)
    dst.mkdir(parents=True, exist_ok=True)
    for name in SAFE_FILES:
        if (src / name).is_file():
            shutil.copyfile(src / name, dst / name)
        elif (dst / name).exists():
            (dst / name).unlink()


def _zero_lr(_progress: float) -> float:
    return 0.0


def load_trusted(zip_path: str | os.PathLike, vecnormalize_path: str | os.PathLike | None, algo: str | None):
    """``(model, vecnormalize_or_None)`` from pickled SB3 files. **Runs any code these files
    contain**: call only for files the user explicitly trusted. Warns."""
    import pickle

    import stable_baselines3 as sb3

    zip_path = Path(zip_path)
    warnings.warn(f"loading pickled model {zip_path} (trusted: its unpickling can run code)",
                  TrustedModelWarning, stacklevel=3)
    classes = {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3, "a2c": sb3.A2C, "ddpg": sb3.DDPG}
    algo = str(algo or "").lower()
    order = [classes[algo]] if algo in classes else list(classes.values())
    model, last = None, None
    for cls in order:
        try:
            # the training schedules are not needed to act (and old ones name classes
            # that no longer exist): replaced instead of unpickled
            model = cls.load(str(zip_path), device="cpu",
                             custom_objects={"learning_rate": 0.0, "lr_schedule": _zero_lr})
            break
        except Exception as e:  # noqa: BLE001 - wrong class or corrupt file: report the last
            last = e
    if model is None:
        raise ModelFormatError(f"cannot load {zip_path}: {type(last).__name__}: {str(last)[:200]}")
    norm = None
    if vecnormalize_path is not None and Path(vecnormalize_path).is_file():
        try:
            with open(vecnormalize_path, "rb") as f:
                norm = pickle.load(f)  # noqa: S301 - explicitly trusted by the caller
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as e:
            raise ModelFormatError(f"{vecnormalize_path}: cannot unpickle ({type(e).__name__})") from None
        if not hasattr(norm, "obs_rms"):
            raise ModelFormatError(f"{vecnormalize_path}: not VecNormalize statistics")
        norm.training = False
        norm.norm_reward = False
    return model, norm


def untrusted_message(what: str, folder: Path) -> str:
    return (f"{what}: {folder} holds only pickled files (model.zip/vecnormalize.pkl), which can run "
            "code when loaded; convert it with agents/scripts/convert_models.py, or pass "
            "--trust-model (trust=True) if you trust its origin")
