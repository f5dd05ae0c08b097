"""``rovtune certify``: the loop certificate of fixed gains and schedules over a grid of
speeds and path radii (rovtune.certify)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import rovtune as rt
from rovtune import certify as CF
from rovtune.policies import make_policy

VEH = rt.Vehicle.builtin("remus100")


def test_the_grid_asks_loop_verdict_at_every_point():
    res = CF.certify("paper", speeds=[1.0, 2.0], radii=[None, 24.0], threads=2)
    assert res["cells"] == [[res["points"][0]["code"], res["points"][1]["code"]],
                            [res["points"][2]["code"], res["points"][3]["code"]]]
    for p in res["points"]:
        kappa = 0.0 if p["radius"] is None else 1.0 / p["radius"]
        v = rt.loop_verdict(VEH, rt.paper_gains(), speed=(p["speed"], p["speed"]), curvature=(kappa, kappa))
        assert (p["verdict"], p["certified"], p["bound"]) == (v["verdict"], v["certified"], v["bound"])
        assert p["code"] == CF.CODES[v["verdict"]] and p["curvature"] == kappa
    # the paper's settings (docs/stability.md): certified on the paper's circle at 2 m/s, not on
    # the line at 1 m/s
    assert res["cells"][1][1] == "C" and res["cells"][0][0] != "C"


def test_verdicts_do_not_depend_on_the_thread_count():
    one = CF.certify("pid", speeds=[1.25, 1.75], radii=[None, 10.0], threads=1)
    two = CF.certify("pid", speeds=[1.25, 1.75], radii=[None, 10.0], threads=2)
    assert one["points"] == two["points"]
    assert one["controller"] == "pid"


def test_a_schedule_is_certified_with_its_gains_at_zero_current():
    pol = make_policy("schedule")
    res = CF.certify(pol, speeds=[1.0, 1.6], radii=[24.0])
    for p in res["points"]:
        want = pol.lookup(np.array([p["speed"]]), np.array([0.0]))[0]
        assert np.array_equal(np.array(list(p["gains"].values())), want)
    # the gains differ between the two speeds, so the schedule is really consulted
    assert res["points"][0]["gains"] != res["points"][1]["gains"]


def test_a_callable_schedule_gets_paper_values_for_the_other_gains(tmp_path):
    (tmp_path / "sched.py").write_text(
        "import numpy as np\n"
        "def gains(u, c):\n"
        "    return np.column_stack([4.0 + u, np.full_like(u, 0.8), np.full_like(u, 0.2), np.full_like(u, 0.3)])\n")
    res = CF.certify(f"schedule:{tmp_path / 'sched.py'}:gains", speeds=[1.5], radii=[24.0])
    g = res["points"][0]["gains"]
    assert (g["K"], g["lambda"], g["Ge"], g["Gu"]) == (5.5, 0.8, 0.2, 0.3)
    assert g["KD"] == float(rt.paper_gains()[list(rt.GAIN_NAMES).index("KD")])


def test_online_policies_are_refused_by_name():
    with pytest.raises(CF.CertifyError, match="oracle.*online"):
        CF.certify("oracle", speeds=[1.5], radii=[24.0])


def test_table_lists_codes_by_radius_and_speed():
    res = {"policy": "x", "speeds": [1.0, 2.0], "radii": [None, 24.0], "cells": [["R", "U"], ["C", "C"]]}
    t = CF.table(res)
    assert "| x | 1 m/s | 2 m/s |" in t and "| line | R | U |" in t and "| R 24 m | C | C |" in t
    assert t.endswith("certified at 2 of 4 points")


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "rovtune.cli", "certify", *map(str, args)], capture_output=True,
                          text=True, timeout=300, cwd=cwd)


def test_cli_writes_verdicts_provenance_and_the_map(tmp_path):
    out = tmp_path / "cert"
    r = _cli("paper,mine=pid", "--speeds", "1.5,2", "--radii", "line,24", "--threads", "2", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "| paper | 1.5 m/s | 2 m/s |" in r.stdout and "| mine |" in r.stdout
    doc = json.loads((out / "certify.json").read_text())
    assert [p["label"] for p in doc["policies"]] == ["paper", "mine"]
    assert doc["policies"][1]["controller"] == "pid"
    assert doc["provenance"]["vehicle_toml"].startswith("sha256:") and doc["provenance"]["engine_build"]
    assert doc["policies"][0]["provenance"]["gains"]
    assert doc["envelope"] == CF.DEFAULT_ENVELOPE
    direct = CF.certify("paper", speeds=[1.5, 2.0], radii=[None, 24.0])
    assert doc["policies"][0]["cells"] == direct["cells"]
    assert (out / "certify.png").stat().st_size > 1000
    assert json.loads((out / "manifest.json").read_text())["outputs"] == ["manifest.json", "certify.json", "certify.png"]


def test_cli_envelope_arguments_reach_the_certificate(tmp_path):
    r = _cli("paper", "--speeds", "1.5", "--radii", "24", "--paper-force", "0", "--settle-bound", "1.0",
             "--start", "0.1", "0.01", "--out", tmp_path / "c")
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "c" / "certify.json").read_text())
    assert doc["envelope"] == {"control_period": 0.1, "paper_force": 0.0, "start": [0.1, 0.01], "settle_time": 70.0,
                               "settle_bound": 1.0}
    v = rt.loop_verdict(VEH, rt.paper_gains(), speed=(1.5, 1.5), curvature=(1 / 24, 1 / 24), paper_force=0.0,
                        settle_bound=1.0, start=(0.1, 0.01))
    assert doc["policies"][0]["points"][0]["verdict"] == v["verdict"]


@pytest.mark.parametrize("argv, word", [
    (["--speeds", "0"], "--speeds"),
    (["--speeds", "1,x"], "--speeds"),
    (["--radii", "-3"], "--radii"),
    (["--radii", ","], "--radii"),
    (["--paper-force", "-1"], "--paper-force"),
    (["--settle-bound", "0"], "--settle-bound"),
    (["--vehicle", "no_such_vehicle"], "--vehicle"),
    (["sb3:ppo_fuzzy_tuner"], "online"),
    (["oracle"], "oracle"),
    (["nosuchkind"], "nosuchkind"),
    (["--suite", "test", "--speeds", "1.5"], "--speeds"),
    (["--suite", "test", "--paper-force", "0"], "--paper-force"),
    (["--decisions", "5"], "--decisions"),
])
def test_cli_bad_input_is_one_line_exit_2(tmp_path, argv, word):
    r = _cli(*argv, "--out", tmp_path / "o")
    assert r.returncode == 2, (r.returncode, r.stderr[-600:])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in r.stderr and "error:" in lines[-1] and word in lines[-1], r.stderr
    assert not (tmp_path / "o" / "certify.json").exists()


# --------------------------------------------------------------------------- decisions of a suite
def _small_suite():
    return rt.Suite.builtin("test")


def test_sampled_decisions_are_certified_at_their_operating_point():
    suite = _small_suite()
    res = CF.sample_decisions("paper", suite, range(3), decisions=6, seed=3, threads=2)
    assert res["sampled"] == 6 and res["recorded"] >= 6 and res["episodes"] == 3
    scen = {ep: suite.sample(suite.base_seed + ep) for ep in range(3)}
    for p in res["points"]:
        assert np.array_equal(np.array(list(p["gains"].values())), rt.paper_gains())
        assert p["paper_force"] == scen[p["episode"]]["paper_force"]
        v = rt.loop_verdict(suite.vehicle, rt.paper_gains(), speed=(p["speed"], p["speed"]),
                            curvature=(p["curvature"], p["curvature"]), paper_force=p["paper_force"],
                            control_period=suite.control_period)
        assert (p["verdict"], p["certified"]) == (v["verdict"], v["certified"])
    assert res["loop_certified"] == sum(p["certified"] for p in res["points"]) / 6
    lo, hi = res["loop_certified_ci95"]
    assert lo <= res["loop_certified"] <= hi
    assert sum(res["verdicts"].values()) == 6


def test_the_sample_is_reproducible_and_thread_independent():
    suite = _small_suite()
    a = CF.sample_decisions("pid", suite, range(2), decisions=5, seed=11, threads=1)
    b = CF.sample_decisions("pid", suite, range(2), decisions=5, seed=11, threads=2)
    c = CF.sample_decisions("pid", suite, range(2), decisions=5, seed=12, threads=2)
    assert a["points"] == b["points"]
    assert [(p["episode"], p["decision"]) for p in a["points"]] != [(p["episode"], p["decision"]) for p in c["points"]]


def test_an_online_policy_is_sampled_at_the_gains_it_chose():
    suite = _small_suite()
    res = CF.sample_decisions("sb3:ppo_fuzzy_tuner", suite, range(2), decisions=8, seed=0, threads=2)
    gains = {tuple(p["gains"].values()) for p in res["points"]}
    assert len(gains) > 1  # an online tuner changes its gains between decisions
    assert all(p["decision"] >= 0 for p in res["points"]) and res["sampled"] == 8


def test_cli_suite_mode_writes_the_decisions(tmp_path):
    r = _cli("paper", "--suite", "test", "--episodes", "2", "--decisions", "4", "--out", tmp_path / "d")
    assert r.returncode == 0, r.stderr
    assert "| paper | 4 of " in r.stdout
    doc = json.loads((tmp_path / "d" / "certify.json").read_text())
    assert doc["suite"] == "test" and len(doc["decisions"][0]["points"]) == 4
    assert doc["provenance"]["suite_toml"].startswith("sha256:")
    assert (tmp_path / "d" / "certify.png").stat().st_size > 1000
    r = _cli("paper", "--suite", "test", "--episodes", "100000", "--out", tmp_path / "e")
    assert r.returncode == 2 and "--episodes" in r.stderr.splitlines()[-1], r.stderr
