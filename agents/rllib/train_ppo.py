"""Train the rovtune gain tuner with Ray RLlib PPO (thin script over :mod:`rovtune.rllib`).

    python agents/rllib/train_ppo.py --iterations 50 --num-env-runners 2 --envs-per-runner 64
    python agents/rllib/train_ppo.py --address auto ...   # an existing Ray cluster

Locally it starts Ray with ``--num-cpus`` CPUs, no dashboard, on loopback. Each iteration
prints the mean episode return; the final checkpoint goes to ``--out``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rovtune.rllib import SB3_PPO, build_config, register


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--num-env-runners", type=int, default=1)
    parser.add_argument("--envs-per-runner", type=int, default=SB3_PPO["n_envs"])
    parser.add_argument("--suite", default="train")
    parser.add_argument("--action-mode", default="absolute", choices=("absolute", "residual", "extended"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray)")
    parser.add_argument("--num-cpus", type=int, default=2)
    parser.add_argument("--out", default="logs/rllib_ppo")
    args = parser.parse_args(argv)

    import ray

    if args.address:
        ray.init(address=args.address)
    else:
        ray.init(num_cpus=args.num_cpus, include_dashboard=False)
    try:
        register()
        config = build_config(
            env_config={"suite": args.suite, "action_mode": args.action_mode},
            num_env_runners=args.num_env_runners,
            num_envs_per_env_runner=args.envs_per_runner,
            seed=args.seed,
        )
        algo = config.build_algo()
        t0 = time.perf_counter()
        for i in range(args.iterations):
            result = algo.train()
            runners = result.get("env_runners", {})
            print(f"iter {i + 1:3d}  return {runners.get('episode_return_mean', float('nan')):9.3f}  "
                  f"steps {result.get('num_env_steps_sampled_lifetime', 0)}  "
                  f"{time.perf_counter() - t0:7.1f} s", flush=True)
        path = algo.save(str(Path(args.out).resolve()))
        print(f"checkpoint: {path.checkpoint.path if hasattr(path, 'checkpoint') else path}")
        algo.stop()
    finally:
        ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
