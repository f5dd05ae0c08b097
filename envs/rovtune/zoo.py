"""Models and hyperparameters shipped inside the package (``rovtune/data``), by name.

* trained tuners in the safe format of :mod:`rovtune.model_io`:
  ``rovtune/data/models/NAME/`` (``policy.pt``, ``model.json``, ``normalization.json``,
  ``config.yaml``, ``command.txt``, ``train_log.json``), addressed as ``sb3:NAME``
  (e.g. ``sb3:ppo_fuzzy_tuner``) from any working directory and from the installed wheel;
* rl-zoo3 hyperparameter files: ``rovtune/data/hyperparams/{algo}.yml``, the defaults of
  ``rovtune train`` (which prints the file it read).
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent / "data"
MODELS_DIR = ROOT / "models"
HYPERPARAMS_DIR = ROOT / "hyperparams"
#: The learned tuner of the demo and the docs.
DEFAULT_MODEL = "ppo_fuzzy_tuner"

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]*$")


def is_name(text: str) -> bool:
    """Whether ``text`` is a bare model name (no path separators, no suffix)."""
    return bool(_NAME.match(text))


def model_names() -> list[str]:
    """Names of the shipped models (sorted)."""
    if not MODELS_DIR.is_dir():
        return []
    return sorted(p.name for p in MODELS_DIR.iterdir() if (p / "model.json").is_file())


def model_path(name: str) -> Path:
    """The folder of shipped model ``name``; ``KeyError`` naming the shipped ones otherwise."""
    if name not in model_names():
        raise KeyError(f"no shipped model {name!r} (shipped: {', '.join(model_names()) or 'none'})")
    return MODELS_DIR / name


def hyperparams_file(algo: str) -> Path:
    """The shipped hyperparameter file of ``algo`` (``ppo``, ``sac``, ``td3``, ``ppo_extended``)."""
    return HYPERPARAMS_DIR / f"{algo}.yml"
