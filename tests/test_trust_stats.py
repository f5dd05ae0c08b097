"""Statistics that agree with themselves, computed with scipy.stats rather than
hand-written quantiles: the paired comparison of a metric with missing values
uses the same episodes for every column, and the intervals equal scipy's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from rovtune import stats
from rovtune.compare import compare_results, markdown, to_csv


def _cols(metric_values, n=None):
    v = np.asarray(metric_values, dtype=np.float64)
    n = len(v)
    return {"seed": np.arange(n, dtype=np.float64), "success": np.ones(n), "current_speed": np.full(n, 0.05),
            "converge_time": v}


# reference converges on episodes 0-5 only; "a" converges slowly there but very early on
# episodes the reference never converged (6-9): over its own finite values a looks better
# than the reference (lower mean), over the common episodes it is worse
REF = [10, 12, 11, 13, 10, 12, math.nan, math.nan, math.nan, math.nan]
A = [14, 15, 14, 16, 13, 15, 1, 1, 1, 1]
B = [9, 11, math.nan, 12, 9, 11, 30, 30, math.nan, 30]


@pytest.fixture
def cmp():
    return compare_results({"paper": _cols(REF), "a": _cols(A), "b": _cols(B)}, reference="paper",
                           metric="converge_time")


def test_mean_median_and_paired_columns_use_the_same_episodes(cmp):
    rows = {r["policy"]: r for r in cmp["rows"] if r["bin"] == "all"}
    for lab, vals in (("a", A), ("b", B)):
        r = rows[lab]
        ref, x = np.asarray(REF), np.asarray(vals, dtype=np.float64)
        both = np.isfinite(ref) & np.isfinite(x)
        assert r["n_pairs"] == both.sum()
        assert r["mean"] == pytest.approx(x[both].mean())
        assert r["median"] == pytest.approx(np.median(x[both]))
        assert r["ref_mean"] == pytest.approx(ref[both].mean())
        # the row's own numbers agree: mean - reference mean over the same episodes = paired diff
        assert r["mean"] - r["ref_mean"] == pytest.approx(r["diff_mean"])
        assert math.copysign(1, r["pct_vs_ref"]) == math.copysign(1, r["mean"] - r["ref_mean"])
    assert rows["a"]["pct_vs_ref"] > 0 and rows["a"]["mean"] > rows["a"]["ref_mean"]
    assert rows["paper"]["n_pairs"] == 6


def test_table_shows_the_number_of_pairs(cmp):
    md = markdown(cmp, "s", 10)
    assert "| policy | n | mean |" in md
    assert "| a | 6 |" in md and "| b | 5 |" in md
    assert "missing for some episodes" in md
    head = to_csv(cmp).splitlines()[0].split(",")
    assert "n_pairs" in head and "ref_mean" in head


def test_no_missing_values_no_note():
    c = compare_results({"paper": _cols([1.0, 2, 3]), "a": _cols([2.0, 2, 2])}, reference="paper",
                        metric="converge_time")
    assert "missing" not in markdown(c, "s", 3)
    assert all(r["n_pairs"] == r["n"] for r in c["rows"])


@pytest.mark.parametrize("df", [1, 2, 5, 29, 30, 31, 50, 100, 499, 10_000])
def test_t_quantile_is_scipys(df):
    assert stats.t975(df) == pytest.approx(sps.t.ppf(0.975, df), abs=1e-6)


def test_mean_ci_is_scipys_t_interval():
    x = np.random.default_rng(0).normal(3.0, 2.0, 57)
    m, lo, hi = stats.mean_ci(x)
    slo, shi = sps.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=sps.sem(x))
    assert (lo, hi) == pytest.approx((slo, shi), abs=1e-9)


@pytest.mark.parametrize("k, n", [(0, 10), (3, 10), (10, 10), (480, 500)])
def test_wilson_is_scipys(k, n):
    ci = sps.binomtest(k, n).proportion_ci(0.95, method="wilson")
    assert stats.wilson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)
