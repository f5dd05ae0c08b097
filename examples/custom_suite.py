"""A scenario suite of your own, written as TOML in a few lines, evaluated with two policies.

    python examples/custom_suite.py         # 50 episodes
    python examples/custom_suite.py 4       # a quick try

A suite is data: ranges (a number or ``[low, high]``) that every episode samples, plus an
episode count and a base seed; the same file and seeds give the same episodes anywhere.
``print(rovtune.Suite.builtin("train").to_toml())`` shows a complete suite; ``docs/model.md``
section 9 explains the fields.
The same file works on the command line: ``rovtune evaluate --suite my_circles.toml ...``.
"""

import sys
from pathlib import Path

import rovtune
from rovtune.harness import evaluate

episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 50

Path("my_circles.toml").write_text(f"""
name = "my_circles"
episodes = {episodes}
base_seed = 0
vehicle = "remus100"
duration = 60.0
control_period = 0.1
substeps = 1
paper_mode = false
corridor = 30.0
path = {{ kinds = ["circle", "line"], size = [20.0, 30.0], direction = "random" }}
speed = {{ u_cmd = [1.0, 1.5], k_u = 5.0, step_probability = 0.0, step_time = 30.0, u_cmd_after = 1.5 }}
current = {{ speed = [0.0, 0.3], direction_deg = [-180.0, 180.0], mu = 0.02, sigma_speed = 0.02, sigma_direction = 0.03, max_speed = 0.5 }}
start = {{ along_offset = 0.0, lateral_offset = [-5.0, 5.0], heading_error_deg = [-20.0, 20.0] }}
disturbance = {{ paper_force = 1.0, random_force = 0.0 }}
""")

suite = rovtune.Suite.load("my_circles.toml")  # validated: a bad field is named in the error
print(f"suite {suite.name}: {suite.episodes} episodes of {suite.duration:g} s")
for policy in ("paper", "pid"):
    summary = evaluate(suite, policy, f"out_custom_suite/{policy}", progress=False, plots=False)
    iae = summary["metrics"]["iae_cross_track"]
    print(f"{policy:6s} mean iae_cross_track {iae['mean']:8.2f} m s, success rate {summary['success_rate']['mean']:.2f}")
