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
    assert head[-6:] == list(ROBUST_KEYS) and head[:2] == ["bin", "policy"]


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
