"""rovtune: a fast, honest testbed for tuning underwater-vehicle path-following controllers.

The simulator core is Rust (``rovtune._core``); this package adds Gymnasium environments,
a stable-baselines3 adapter, tuners, the evaluation harness and the ``rovtune`` CLI.
Importing it registers ``rovtune/FuzzyPidTuning-v0`` with Gymnasium.
"""

from rovtune._core import (
    END_REASONS,
    GAIN_NAMES,
    METRIC_NAMES,
    NUM_GAINS,
    OBS_DESCRIPTIONS,
    OBS_NAMES,
    OBS_SCALES,
    OBS_UNITS,
    PATH_KINDS,
    SCENARIO_NAMES,
    TRACE_NAMES,
    ActionError,
    ConfigError,
    Engine,
    RovtuneError,
    StateError,
    Suite,
    Vehicle,
    __version__,
    builtin_suites,
    builtin_vehicles,
    loop_verdict,
    paper_gains,
    trace_episode,
)

#: Unit of each episode metric (docs/model.md section 8; "" for fractions and flags). The
#: rudder terms are in rad for a rudder-steered vehicle, in the normalised command otherwise.
METRIC_UNITS: dict[str, str] = {
    "iae_cross_track": "m s", "rms_cross_track": "m", "max_cross_track": "m", "iae_along_track": "m s",
    "rms_heading_error": "rad", "rudder_effort": "rad^2 s", "rudder_variation": "rad",
    "saturation_fraction": "", "converge_time": "s", "success": "", "diverged": "", "duration": "s",
    "certified_fraction": "",
}

__all__ = [
    "END_REASONS",
    "GAIN_NAMES",
    "METRIC_NAMES",
    "METRIC_UNITS",
    "NUM_GAINS",
    "OBS_DESCRIPTIONS",
    "OBS_NAMES",
    "OBS_SCALES",
    "OBS_UNITS",
    "PATH_KINDS",
    "SCENARIO_NAMES",
    "TRACE_NAMES",
    "ActionError",
    "ConfigError",
    "Engine",
    "RovtuneError",
    "StateError",
    "Suite",
    "Vehicle",
    "__version__",
    "builtin_suites",
    "builtin_vehicles",
    "loop_verdict",
    "paper_gains",
    "trace_episode",
]


def _register() -> None:
    import gymnasium

    env_id = "rovtune/FuzzyPidTuning-v0"
    if env_id in gymnasium.registry:
        return
    gymnasium.register(
        id=env_id,
        entry_point="rovtune.envs.tuning:FuzzyPidTuningEnv",
        vector_entry_point="rovtune.envs.vector:FuzzyPidTuningVectorEnv",
    )


_register()
