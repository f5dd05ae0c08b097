"""One-off conversion of pickled SB3 model folders into rovtune's safe model format.

    python agents/scripts/convert_models.py SRC_FOLDER DEST_FOLDER [--check-episodes 300]

Reads ``SRC_FOLDER/model.zip`` and ``SRC_FOLDER/vecnormalize.pkl`` **with unpickling** (run it
only on folders you trust, e.g. the project's own training output), writes ``policy.pt``,
``model.json`` and ``normalization.json`` (:mod:`rovtune.model_io`) into ``DEST_FOLDER`` and
copies the run's records (``config.yaml``, ``command.txt``, ``train_log.json``, other
``*.json``). Then checks that the converted model is the same tuner:

* the actions of both loads are bit-identical on every observation of a rollout of
  ``--check-episodes`` episodes of the ``test`` suite (all decisions, 256-row chunks);
* the episode metrics of both on the first ``--check-episodes`` episodes of ``test``
  (``rovtune.harness.run_batch``) are identical rows.

Exit code 1 if either check fails. The shipped models (``rovtune/data/models``) were converted
from the pickled ``agents/models/*`` of commit 68e95349 with this script.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import warnings
from pathlib import Path

import numpy as np

import rovtune
from rovtune import harness, model_io
from rovtune.policies import SB3Policy

RECORDS = ("config.yaml", "command.txt", "train_log.json")


def convert(src: Path, dest: Path) -> None:
    import yaml

    config = yaml.safe_load((src / "config.yaml").read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", model_io.TrustedModelWarning)
        model, norm = model_io.load_trusted(src / "model.zip", src / "vecnormalize.pkl", config.get("algo"))
    model_io.save_safe(model, norm, dest, algo=config["algo"], optimizer=False)
    for f in sorted(src.iterdir()):
        if f.name in RECORDS or (f.suffix == ".json" and f.is_file()):
            shutil.copyfile(f, dest / f.name)


def check(src: Path, dest: Path, episodes: int) -> bool:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", model_io.TrustedModelWarning)
        old = SB3Policy(src / "model.zip", trust=True)
    new = SB3Policy(dest)
    suite = rovtune.Suite.builtin("test").with_overrides({"episodes": episodes})
    eng = rovtune.Engine(suite, episodes, autoreset="disabled", threads=1, **new.engine_kwargs())
    obs = eng.reset(np.arange(episodes, dtype=np.uint64) + np.uint64(suite.base_seed))
    total, same = 0, True
    for _ in range(eng.max_decisions + 1):
        if eng.done().all():
            break
        a_old, a_new = old.predict(obs), new.predict(obs)
        total += len(obs)
        same &= bool(np.array_equal(a_old, a_new))
        obs = eng.step(np.ascontiguousarray(np.clip(a_new, -1, 1)))[0]
    eng.close()
    print(f"{dest.name}: actions on {total} observations: {'bit-identical' if same else 'DIFFER'}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", model_io.TrustedModelWarning)
        rows_old = harness.run_batch(suite, old, list(range(episodes)), threads=1)
    rows_new = harness.run_batch(suite, new, list(range(episodes)), threads=1)
    rows_same = rows_old == rows_new
    print(f"{dest.name}: episode metrics of {episodes} test episodes: {'identical' if rows_same else 'DIFFER'}")
    return same and rows_same


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("src", type=Path, help="trusted folder with model.zip and vecnormalize.pkl")
    parser.add_argument("dest", type=Path, help="output folder (safe format)")
    parser.add_argument("--check-episodes", type=int, default=300)
    args = parser.parse_args(argv)
    convert(args.src, args.dest)
    return 0 if check(args.src, args.dest, args.check_episodes) else 1


if __name__ == "__main__":
    sys.exit(main())
