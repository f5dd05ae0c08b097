"""Gains over one episode: each policy's `K`, `lambda`, `Ge`, `Gu` against time, the online tuners
one point per decision, next to the clairvoyant `oracle-schedule` (piecewise constant over its
phases), the `oracle` constant and the paper's settings (docs/agents.md, "Held-out comparison").

    PYTHONPATH=envs python agents/scripts/gain_trajectory.py --out docs/figures --suite test --episode 0

writes ``OUT/gain_trajectory.png`` and ``OUT/gain_trajectory.json`` (every policy's decision
times, gains and the episode's ``iae_cross_track``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

DEFAULT_POLICIES = ("paper", "oracle", "oracle-schedule", "learned=sb3:ppo_fuzzy_tuner",
                    "learned-ext=sb3:ppo_extended_tuner")
SHOWN = ("K", "lambda", "Ge", "Gu")


def trajectory(suite, episode: int, spec: str, threads: int | None = 1) -> dict:
    """Decision start times (s), the gains in force over each decision ``(decisions, NUM_GAINS)``
    and the episode's ``iae_cross_track`` for policy ``spec`` on episode ``episode`` of ``suite``."""
    import rovtune as rt
    from rovtune.harness import engine_kwargs, seeds_of
    from rovtune.policies import make_policy

    pol = make_policy(spec)
    seeds = seeds_of(suite, [int(episode)])
    fixed = pol.episode_gains(suite, seeds, threads=threads)
    eng = rt.Engine(suite, 1, threads=threads, autoreset="disabled", **engine_kwargs(pol))
    try:
        obs = eng.reset(seeds)
        times, gains = [], []
        if fixed is None:
            pol.start(eng, obs)
        while not eng.done()[0]:
            t = float(eng.info()["time"][0])
            if fixed is not None:
                obs = eng.step_gains(np.ascontiguousarray(fixed, dtype=np.float64))[0]
            else:
                out = pol.act(eng, obs)
                step = eng.step_gains if pol.output == "gains" else eng.step
                obs = step(np.ascontiguousarray(out, dtype=np.float64 if pol.output == "gains" else np.float32))[0]
            times.append(t)
            gains.append(eng.gains()[0].copy())
        iae = float(eng.episode_metrics()["iae_cross_track"][0])
    finally:
        eng.close()
    return {"time": np.asarray(times), "gains": np.asarray(gains), "iae_cross_track": iae}


def plot(runs: dict[str, dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import rovtune as rt

    fig, axes = plt.subplots(len(SHOWN), 1, figsize=(8, 8), sharex=True)
    styles = {"paper": dict(color="0.4", ls=":"), "oracle": dict(color="tab:green", ls="--"),
              "oracle-schedule": dict(color="tab:green", lw=2.0)}
    for name, run in runs.items():
        label = f"{name} (IAE {run['iae_cross_track']:.1f})"
        for ax, g in zip(axes, SHOWN):
            j = rt.GAIN_NAMES.index(g)
            ax.step(run["time"], run["gains"][:, j], where="post", label=label, **styles.get(name, {}))
    for ax, g in zip(axes, SHOWN):
        ax.set_ylabel(g)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(title)
    axes[0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--suite", default="test", help="builtin suite or TOML file (default test)")
    p.add_argument("--episode", type=int, default=0, help="episode index in the suite (default 0)")
    p.add_argument("--policies", default=",".join(DEFAULT_POLICIES), help="comma-separated policy specs")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)

    from rovtune.harness import load_suite

    suite = load_suite(args.suite)
    runs = {}
    for item in args.policies.split(","):
        name, _, spec = item.partition("=")
        runs[name] = trajectory(suite, args.episode, spec or name, threads=args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    plot(runs, args.out / "gain_trajectory.png", f"{args.suite} episode {args.episode}: gains over the episode")
    data = {name: {"time": r["time"].tolist(), "gains": r["gains"].tolist(), "iae_cross_track": r["iae_cross_track"]}
            for name, r in runs.items()}
    (args.out / "gain_trajectory.json").write_text(json.dumps(data))
    for name, r in runs.items():
        print(f"{name}: iae_cross_track {r['iae_cross_track']:.3f}, {len(r['time'])} decisions")
    print(f"wrote {args.out / 'gain_trajectory.png'}, gain_trajectory.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
