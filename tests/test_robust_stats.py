"""rliable's robust aggregates beside the paired t interval in ``compare``: interquartile mean
and probability of improvement, each with a 95 % bootstrap interval (computed with
scipy.stats, see rovtune.stats.robust_paired)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats as sps

from rovtune import stats
from rovtune.compare import ROBUST_KEYS, compare_results, markdown, to_csv


def _data(n=200, seed=3):
    g = np.random.default_rng(seed)
    ref = g.gamma(2.0, 3.0, n)
    return ref, ref * 0.9 + g.normal(0.0, 1.0, n)


def test_iqm_and_probability_of_improvement_by_definition():
    ref, x = _data()
    out = stats.robust_paired(ref, x)
    s = np.sort(x)
    assert out["iqm"] == pytest.approx(s[50:150].mean())  # the middle half of 200 values
    assert out["ref_iqm"] == pytest.approx(np.sort(ref)[50:150].mean())
    wins = (x[:, None] < ref[None, :]).mean() + 0.5 * (x[:, None] == ref[None, :]).mean()
    assert out["poi"] == pytest.approx(wins, abs=1e-12)
    assert out["iqm_lo"] < out["iqm"] < out["iqm_hi"]
    assert out["poi_lo"] < out["poi"] < out["poi_hi"]


def test_bootstrap_interval_is_scipys_paired_percentile_bootstrap_and_deterministic():
    ref, x = _data(80)
    out = stats.robust_paired(ref, x)
    assert stats.robust_paired(ref, x) == out  # seeded: the same episodes give the same intervals
    res = sps.bootstrap((x,), lambda v, axis=-1: sps.trim_mean(v, 0.25, axis=axis), vectorized=True,
                        n_resamples=stats.BOOTSTRAP_RESAMPLES, method="percentile",
                        rng=np.random.default_rng(stats.BOOTSTRAP_SEED))
    # the same generator and resamples; paired resampling draws one index set for both samples
    assert (out["iqm_lo"], out["iqm_hi"]) == pytest.approx(tuple(res.confidence_interval), rel=0.05)


def test_non_finite_values_are_left_out_in_pairs_and_tiny_samples_give_none():
    ref, x = _data(50)
    x2, ref2 = x.copy(), ref.copy()
    x2[3], ref2[7] = np.nan, np.inf
    keep = np.ones(50, bool)
    keep[[3, 7]] = False
    assert stats.robust_paired(ref2, x2) == stats.robust_paired(ref[keep], x[keep])
    assert all(v is None for v in stats.robust_paired([1.0], [2.0]).values())
    same = stats.robust_paired([2.0, 2.0, 2.0], [2.0, 2.0, 2.0])
    assert same["iqm"] == same["iqm_lo"] == same["iqm_hi"] == 2.0 and same["poi"] == 0.5


def test_compare_rows_table_and_csv_carry_them():
    ref, x = _data(60)
    cols = lambda v: {"seed": np.arange(60), "iae_cross_track": v, "success": np.ones(60),  # noqa: E731
                      "current_speed": np.linspace(0.0, 0.5, 60)}
    cmp = compare_results({"paper": cols(ref), "better": cols(x)}, reference="paper")
    rows = {r["policy"]: r for r in cmp["rows"] if r["bin"] == "all"}
    want = stats.robust_paired(ref, x)
    assert {k: rows["better"][k] for k in ROBUST_KEYS} == {k: want[k] for k in ROBUST_KEYS}
    assert math.isnan(rows["paper"]["poi"]) and rows["paper"]["iqm"] == pytest.approx(want["ref_iqm"])
    md = markdown(cmp, "s", 60)
    assert "| policy | IQM [95% CI] | P(better than paper) [95% CI] |" in md
    assert f"| better | {rows['better']['iqm']:.3f} [" in md
    head = to_csv(cmp).splitlines()[0].split(",")
    assert head[-6:] == list(ROBUST_KEYS) and head[:3] == ["bin", "policy", "group"]


def _table_cols(v, n, kinds, cert):
    return {"seed": np.arange(n), "iae_cross_track": v, "success": np.ones(n), "current_speed": np.linspace(0.0, 0.5, n),
            "path": np.asarray(kinds, dtype=object), "certified_fraction": cert}


def test_main_table_has_iqm_and_certified_fraction_and_path_kind_bins():
    ref, x = _data(60)
    kinds = ["line", "circle", "spline"] * 20
    cert_ref, cert_x = np.linspace(0.0, 1.0, 60), np.r_[np.ones(30), np.zeros(30)]
    cmp = compare_results({"paper": _table_cols(ref, 60, kinds, cert_ref), "better": _table_cols(x, 60, kinds, cert_x)},
                          reference="paper")
    assert cmp["groups"]["path_kind"] == ["circle", "line", "spline"]  # rovtune.PATH_KINDS order, only those present
    rows = {(r["bin"], r["policy"]): r for r in cmp["rows"]}
    assert {r["group"] for r in cmp["rows"]} == {"all", "current_speed", "path_kind"}
    sel = np.asarray(kinds) == "line"
    line = rows[("line", "better")]
    assert line["n"] == 20 and line["mean"] == pytest.approx(x[sel].mean())
    assert line["pct_vs_ref"] == pytest.approx(100 * (x[sel] - ref[sel]).mean() / ref[sel].mean())
    assert line["iqm"] == pytest.approx(sps.trim_mean(x[sel], 0.25))
    assert line["certified_fraction"] == pytest.approx(cert_x[sel].mean())
    assert rows[("all", "paper")]["certified_fraction"] == pytest.approx(0.5)
    assert rows[("all", "better")]["certified_fraction"] == pytest.approx(0.5)
    md = markdown(cmp, "s", 60)
    assert "| policy | n | mean | vs paper | paired diff [95% CI] | median | IQM | success rate | certified |" in md
    b = rows[("all", "better")]
    assert f"| {b['median']:.3f} | {b['iqm']:.3f} | 100.0 % | 50.0 % |" in md
    assert "Per path kind: mean iae_cross_track" in md and "| circle (n=20) | line (n=20) | spline (n=20) |" in md
    lines = to_csv(cmp).splitlines()
    head = lines[0].split(",")
    assert "certified_fraction" in head
    csv_line = next(ln for ln in lines if ln.startswith("line,better,path_kind,20,"))
    assert float(csv_line.split(",")[head.index("certified_fraction")]) == pytest.approx(cert_x[sel].mean())


def test_columns_without_path_or_certified_fraction_still_compare():
    ref, x = _data(20)
    cols = lambda v: {"seed": np.arange(20), "iae_cross_track": v, "success": np.ones(20),  # noqa: E731
                      "current_speed": np.full(20, 0.05)}
    cmp = compare_results({"paper": cols(ref), "b": cols(x)}, reference="paper")
    assert cmp["groups"]["path_kind"] == [] and all(math.isnan(r["certified_fraction"]) for r in cmp["rows"])
    assert "| n/a |" in markdown(cmp, "s", 20) and "Per path kind" not in markdown(cmp, "s", 20)


def test_higher_is_better_metrics_flip_the_probability_of_improvement():
    ref, x = _data(40)
    low = stats.robust_paired(ref, x)
    high = stats.robust_paired(ref, x, lower_is_better=False)
    assert high["poi"] == pytest.approx(1.0 - low["poi"]) and high["iqm"] == low["iqm"]
    assert high["poi_lo"] == pytest.approx(1.0 - low["poi_hi"]) and high["poi_hi"] == pytest.approx(1.0 - low["poi_lo"])


def test_train_final_evaluation_uses_compares_paired_t_interval():
    """``rovtune train``'s final evaluation reports the paired difference with the same Student-t
    interval as ``rovtune compare`` (it had its own normal approximation)."""
    from rovtune.train import summarize_paired

    paper, learned = _data(30)
    s = summarize_paired({"iae_cross_track": learned, "success": np.ones(30)},
                         {"iae_cross_track": paper, "success": np.ones(30)})
    d = learned - paper
    lo, hi = sps.t.interval(0.95, len(d) - 1, loc=d.mean(), scale=sps.sem(d))
    assert s["paired_diff_mean"] == pytest.approx(d.mean())
    assert s["paired_diff_ci95"] == pytest.approx([lo, hi], abs=1e-12)
