"""An online policy of your own: a ``rovtune.policies.Policy`` subclass that looks at the
observation every decision interval and picks the gains.

    python examples/custom_policy.py        # 20 test episodes
    python examples/custom_policy.py 4      # a quick try

``act(engine, obs)`` gets the engine and its observations ``(num_envs, obs_dim)`` (columns in
``rovtune.OBS_NAMES`` order, scaled as ``rovtune.OBS_SCALES`` says) and returns gains
``(num_envs, rovtune.NUM_GAINS)``. From the command line::

    rovtune evaluate --suite test --policy policy:./examples/custom_policy.py:CrossTrackBoost --out out
"""

import sys

import numpy as np

import rovtune
from rovtune.policies import Policy

CROSS_TRACK = rovtune.OBS_NAMES.index("cross_track")
GU = rovtune.GAIN_NAMES.index("Gu")


class CrossTrackBoost(Policy):
    """The paper's gains, with a larger fuzzy output gain Gu while far from the path.

    An illustration of the interface, not a good policy (it does not beat the paper's gains).
    """

    spec = "policy:examples/custom_policy.py:CrossTrackBoost"

    def act(self, engine, obs):
        l_n = obs[:, CROSS_TRACK] * rovtune.OBS_SCALES[CROSS_TRACK]  # metres
        gains = np.tile(rovtune.paper_gains(), (engine.num_envs, 1))
        gains[:, GU] = np.where(np.abs(l_n) > 2.0, 0.6, 0.35)
        return gains


if __name__ == "__main__":
    from rovtune.harness import evaluate

    episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    suite = rovtune.Suite.builtin("test").with_overrides({"episodes": episodes})
    for name, policy in (("paper", "paper"), ("CrossTrackBoost", CrossTrackBoost())):
        summary = evaluate(suite, policy, f"out_custom_policy/{name}", progress=False, plots=False)
        print(f"{name:16s} mean iae_cross_track {summary['metrics']['iae_cross_track']['mean']:8.2f} m s")
