"""A gain schedule of your own: a Python function of the commanded speed and the current.

    python examples/custom_schedule.py      # 20 test episodes
    python examples/custom_schedule.py 4    # a quick try

The function gets float64 arrays of shape ``(n,)`` (one entry per environment, at every
decision interval) and returns the fuzzy gains ``K, lambda, Ge, Gu`` as ``(n, 4)`` (the other
gains keep the paper's values) or all ``rovtune.NUM_GAINS`` gains as ``(n, 9)``. From the
command line the same function is the policy ``schedule:./examples/custom_schedule.py:gains``::

    rovtune evaluate --suite test --policy schedule:./examples/custom_schedule.py:gains --out out
"""

import sys

import numpy as np


def gains(u_cmd: np.ndarray, current_speed: np.ndarray) -> np.ndarray:
    """Steeper fuzzy P term when slow or in a strong current (Ge in rad).

    An illustration of the interface, not a good schedule: on ``test`` it does worse than the
    paper's gains (``rovtune tune --schedule`` optimises a real one).
    """
    k = np.where(u_cmd < 1.4, 7.0, 5.0)
    lam = np.full_like(u_cmd, 0.9)
    ge = np.deg2rad(10.0 - 8.0 * np.clip(current_speed, 0.0, 0.5))
    gu = np.full_like(u_cmd, 0.35)
    return np.stack([k, lam, ge, gu], axis=1)


if __name__ == "__main__":
    import rovtune
    from rovtune.harness import evaluate

    episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    suite = rovtune.Suite.builtin("test").with_overrides({"episodes": episodes})
    for name, policy in (("paper", "paper"), ("schedule", f"schedule:{__file__}:gains")):
        summary = evaluate(suite, policy, f"out_custom_schedule/{name}", progress=False, plots=False)
        print(f"{name:10s} mean iae_cross_track {summary['metrics']['iae_cross_track']['mean']:8.2f} m s")
