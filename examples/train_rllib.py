"""Train an online gain tuner with Ray RLlib PPO on the native vector environment.

    python examples/train_rllib.py          # 20 iterations of 256 x 100 steps
    python examples/train_rllib.py 2        # a quick try (2 small iterations)

``rovtune.rllib.build_config`` mirrors the SB3 hyperparameters of ``ppo.yml`` (its docstring
says where RLlib differs); ``register`` makes the environment known to Ray's workers. Needs
``pip install 'rovtune[ray]'``.
"""

import sys

import ray

from rovtune.rllib import build_config, register

iterations = int(sys.argv[1]) if len(sys.argv) > 1 else 20
small = iterations < 5  # a quick try: 8 environments, 50-step rollouts, in the driver process

ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, _node_ip_address="127.0.0.1")
try:
    register()
    if small:
        config = build_config(num_env_runners=0, num_envs_per_env_runner=8, rollout_fragment_length=50,
                              minibatch_size=100, num_epochs=1)
    else:
        config = build_config()
    algo = config.build_algo()
    for i in range(iterations):
        result = algo.train()
        print(f"iteration {i + 1}: mean episode return {result['env_runners'].get('episode_return_mean', float('nan')):.3f}")
    algo.stop()
finally:
    ray.shutdown()
