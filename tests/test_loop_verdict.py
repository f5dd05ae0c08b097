"""`rovtune.loop_verdict`: the loop certificate (docs/stability.md) from Python.

The verdicts agree with the core's documented table for the paper's settings, the engine's
own plant refutes a limit cycle the linearised model misses, and bad input is a typed error
that names the argument.
"""

from __future__ import annotations

import numpy as np
import pytest

import rovtune as rt

REMUS = rt.Vehicle.builtin("remus100")
CIRCLE = (1.0 / 24.0, 1.0 / 24.0)


def test_paper_settings_on_the_circle_with_the_force():
    # docs/stability.md, "The paper's settings": certified at 1.5 m/s, refuted at 1.0 m/s
    v = rt.loop_verdict(REMUS, speed=(1.5, 1.5), curvature=CIRCLE, paper_force=1.0)
    assert v == {"certified": True, "verdict": "certified", "speed": None, "curvature": None, "start": None, "bound": None}
    v = rt.loop_verdict(REMUS, rt.paper_gains(), speed=(1.0, 1.0), curvature=CIRCLE)
    assert not v["certified"] and v["verdict"] == "refuted"
    assert v["speed"] == 1.0 and v["curvature"] == pytest.approx(1.0 / 24.0)
    lat, hdg = v["start"]
    assert abs(lat) <= 0.2 and abs(hdg) <= 0.02


def test_the_engine_refutes_what_the_model_misses():
    # falsification seed 3, a circle of 13.1 m at 1.03 m/s without force (the core test
    # `the_engine_refutes_a_limit_cycle_the_model_misses`)
    g = [1.483980598864184, 0.8603402559868504, 0.03076355722466828, 0.13504852329058206, 1.392946937328095,
         0.9359848207124926, 2.775403162464198, 0.29251149736937926, 1.3191382082373775]
    u, k = 1.0302096744671145, 0.07616725511261024
    v = rt.loop_verdict(REMUS, np.asarray(g), speed=(u, u), curvature=(k, k), paper_force=0.0)
    assert v["verdict"] == "refuted_by_engine" and v["start"] is not None


@pytest.mark.parametrize(
    ("kwargs", "error", "names"),
    [
        ({"gains": [float("nan")] + [1.0] * 8}, rt.ActionError, "gains"),
        ({"gains": [1.0] * 8}, rt.ActionError, "gains"),
        ({"gains": [1.0, 0.5, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0, 1.0]}, rt.ActionError, "Kp"),
        ({"speed": (2.0, 1.0)}, rt.ConfigError, "speed"),
        ({"curvature": (-0.1, 0.1)}, rt.ConfigError, "curvature"),
        ({"start": (-0.2, 0.02)}, rt.ConfigError, "start"),
        ({"paper_force": float("inf")}, rt.ConfigError, "paper_force"),
        ({"control_period": 0.0}, rt.ConfigError, "control_period"),
        ({"settle_bound": 0.0}, rt.ConfigError, "settle_bound"),
        ({"settle_time": 2e4, "control_period": 0.1}, rt.ConfigError, "settle_time"),
        ({"speed": (float("nan"), 1.0)}, rt.ConfigError, "speed"),
        ({"controller": "lqr"}, rt.ConfigError, "controller"),
    ],
)
def test_bad_input_is_a_typed_error_naming_the_argument(kwargs, error, names):
    with pytest.raises(error, match=names):
        rt.loop_verdict(REMUS, **kwargs)
    assert issubclass(error, ValueError)


def test_stub_matches_the_native_signature():
    import ast
    import inspect
    from pathlib import Path

    stub = ast.parse((Path(rt.__file__).parent / "_core.pyi").read_text())
    fn = next(n for n in stub.body if isinstance(n, ast.FunctionDef) and n.name == "loop_verdict")
    stub_kw = {a.arg: ast.literal_eval(d) for a, d in zip(fn.args.kwonlyargs, fn.args.kw_defaults)}
    native = inspect.signature(rt.loop_verdict).parameters
    native_kw = {k: p.default for k, p in native.items() if p.kind is inspect.Parameter.KEYWORD_ONLY}
    assert stub_kw == native_kw
    assert [a.arg for a in fn.args.args] == [k for k, p in native.items() if p.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD]
