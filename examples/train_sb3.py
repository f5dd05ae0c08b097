"""Train an online gain tuner with plain stable-baselines3 PPO, then evaluate it.

    python examples/train_sb3.py            # 200 000 steps (a few minutes on 2 cores)
    python examples/train_sb3.py 2000       # a quick try

``rovtune.sb3.RovtuneVecEnv`` is an SB3 ``VecEnv`` stepping all environments in one Rust
engine; everything else is ordinary SB3 (``VecNormalize``, ``PPO``, ``model.predict``). The
evaluation uses the Gymnasium environment on held-out ``test`` episodes. Needs the agents
extra: ``pip install 'rovtune[agents]'``.
"""

import sys

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

import rovtune  # noqa: F401  (registers rovtune/FuzzyPidTuning-v0)
from rovtune.sb3 import RovtuneVecEnv

steps = int(sys.argv[1]) if len(sys.argv) > 1 else 200_000

venv = VecNormalize(RovtuneVecEnv("train", num_envs=16, seed=0), norm_obs=True, norm_reward=True)
model = PPO("MlpPolicy", venv, n_steps=100, batch_size=400, gamma=0.99, seed=0, verbose=0)
model.learn(total_timesteps=steps)
venv.training = False  # freeze the observation statistics

env = gym.make("rovtune/FuzzyPidTuning-v0", suite="test")
for episode in range(3):
    obs, info = env.reset(seed=9_000_000 + episode)
    done = False
    while not done:
        action, _ = model.predict(venv.normalize_obs(obs[None]), deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action[0])
        done = terminated or truncated
    m = info["metrics"]
    print(f"episode {episode}: iae_cross_track {m['iae_cross_track']:8.2f} m s, success {m['success']:.0f}")
env.close()
venv.close()
assert np.isfinite(m["iae_cross_track"])
