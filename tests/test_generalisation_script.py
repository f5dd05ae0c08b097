"""``agents/scripts/generalisation.py --quick``: the generalisation tables of the shipped tuners
have the expected rows and columns, and their numbers are those of a direct computation (the
paper row from the engine itself, a tuner row's paired statistics with scipy from the episodes
files)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.stats as sps

import rovtune as rt
from rovtune import zoo
from rovtune.harness import read_episodes

import repo_scripts


@pytest.fixture(scope="module")
def script():
    return repo_scripts.load("agents/scripts/generalisation.py")


@pytest.fixture(scope="module")
def run(script, tmp_path_factory):
    out = tmp_path_factory.mktemp("generalisation")
    assert script.main(["--out", str(out), "--quick", "--suites", "bluerov2", "--no-progress"]) == 0
    return out


def _table(md: str, header_start: str) -> dict[str, list[str]]:
    """The rows (label -> cells) of the markdown table whose header starts with ``header_start``."""
    lines = md.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(header_start))
    rows = {"header": [c.strip() for c in lines[i].strip("|").split("|")]}
    for ln in lines[i + 2:]:
        if not ln.startswith("|"):
            break
        cells = [c.strip() for c in ln.strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    return rows


def _pct_ci(ref, x) -> str:
    d = x - ref
    lo, hi = sps.t.interval(0.95, len(d) - 1, loc=d.mean(), scale=sps.sem(d))
    m = ref.mean()
    return f"{100 * d.mean() / m:+.1f} % [{100 * lo / m:+.1f}, {100 * hi / m:+.1f}]"


def test_tables_have_every_policy_and_column(run, script):
    md = (run / "generalisation.md").read_text()
    assert "## `bluerov2`" in md
    main = _table(md, "| policy | mean | median | IQM |")
    assert main["header"] == ["policy", "mean", "median", "IQM", "vs paper [95% CI]", "vs best constant [95% CI]",
                              "vs oracle [95% CI]", "gap closed", "success", "certified"]
    tuners = zoo.model_names()
    assert tuners, "no shipped tuner"
    assert set(main) - {"header"} >= {"paper", "optimized", "optimized-bluerov2", "oracle", *tuners}
    ceiling = _table(md, "| policy | mean | IQM | vs paper [95% CI] | vs oracle-schedule")
    assert "oracle-schedule" in ceiling and set(tuners) <= set(ceiling)
    kinds = read_episodes(run / "bluerov2" / "compare" / "paper" / "episodes.csv")["path"]
    present = [k for k in rt.PATH_KINDS if k in set(kinds)]
    assert len(present) > 1  # the quick run's episodes cover several path kinds
    per_path = _table(md, "| policy | " + " | ".join(f"{k} (n={int((kinds == k).sum())})" for k in present) + " |")
    assert set(per_path) - {"header"} == set(main) - {"header"}
    for f in ("generalisation.json", "vs_paper.png", "per_bin.png", "suites/bluerov2.toml"):
        assert (run / f).stat().st_size > 0, f
    suite = rt.Suite.load(str(run / "suites" / "bluerov2.toml"))
    assert suite.vehicle.to_toml() == rt.Vehicle.builtin("bluerov2_heavy").to_toml()


def test_numbers_equal_a_direct_computation(run, script):
    md = (run / "generalisation.md").read_text()
    main = _table(md, "| policy | mean | median | IQM |")
    # the paper row from the engine itself, not from the harness's files
    suite = rt.Suite.load(str(run / "suites" / "bluerov2.toml")).with_overrides(
        {"episodes": script.QUICK["episodes"]})
    n = suite.episodes
    eng = rt.Engine(suite, n, threads=1, autoreset="disabled")
    eng.reset(np.arange(n, dtype=np.uint64) + np.uint64(suite.base_seed))
    eng.run_gains(np.tile(rt.paper_gains(), (n, 1)))
    paper = eng.episode_metrics()
    eng.close()
    iae = paper["iae_cross_track"]
    assert main["paper"][:3] == [f"{iae.mean():.2f}", f"{np.median(iae):.2f}", f"{sps.trim_mean(iae, 0.25):.2f}"]
    assert main["paper"][-1] == f"{100 * paper['certified_fraction'].mean():.1f} %"
    # a tuner row: paired against paper and against its best constant, with scipy
    rec = json.loads((run / "generalisation.json").read_text())["bluerov2"]
    fam = rec["families"]["4"]  # the 4-gain tuners; on bluerov2 their best constant is the vehicle's own
    t, const = fam["tuners"][0], fam["constant"][0]
    assert const == "optimized-bluerov2" and (run / "bluerov2" / "tune" / "cma" / "gains.json").is_file()
    base = run / "bluerov2" / "compare"
    x = read_episodes(base / t / "episodes.csv")
    ref = read_episodes(base / "paper" / "episodes.csv")["iae_cross_track"]
    c = read_episodes(base / const / "episodes.csv")["iae_cross_track"]
    np.testing.assert_array_equal(ref, iae)
    v = x["iae_cross_track"]
    cells = main[t]
    assert cells[:3] == [f"{v.mean():.2f}", f"{np.median(v):.2f}", f"{sps.trim_mean(v, 0.25):.2f}"]
    assert cells[3] == _pct_ci(ref, v)
    assert cells[4] == _pct_ci(c, v)
    assert cells[7] == f"{100 * x['success'].mean():.1f} %"
    assert cells[8] == f"{100 * x['certified_fraction'].mean():.1f} %"
    # the ceiling: the oracle schedule on the first episodes, the tuner's first rows of the same episodes
    m = script.QUICK["schedule_episodes"]
    ceiling = _table(md, "| policy | mean | IQM | vs paper [95% CI] | vs oracle-schedule")
    s = read_episodes(run / "bluerov2" / "schedule" / "oracle-schedule" / "episodes.csv")["iae_cross_track"]
    assert len(s) == m and ceiling["oracle-schedule"][0] == f"{s.mean():.2f}"
    assert ceiling[t][3] == _pct_ci(s, v[:m])
