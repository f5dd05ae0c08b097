"""Statistics of the harness: 95 % t intervals of means, paired differences, Wilson
intervals of rates, and the robust aggregates of rliable (interquartile mean, probability of
improvement, bootstrap intervals). Quantiles, the Wilson interval, the trimmed mean, the
Mann-Whitney statistic and the bootstrap come from :mod:`scipy.stats` (imported when used:
it takes about a second to import).

Every function ignores non-finite values (for ``converge_time``, NaN means "never
converged"; its count is reported separately)."""

from __future__ import annotations

import math

import numpy as np


def t975(df: int) -> float:
    """The 97.5 % quantile of Student's t with ``df`` degrees of freedom
    (``scipy.stats.t.ppf``); NaN for ``df < 1``."""
    if df < 1:
        return math.nan
    from scipy.stats import t

    return float(t.ppf(0.975, df))


def _finite(x) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).ravel()
    return a[np.isfinite(a)]


def mean_ci(x) -> tuple[float, float, float]:
    """Mean and its 95 % t interval ``(mean, low, high)`` over the finite values."""
    a = _finite(x)
    n = len(a)
    if n == 0:
        return math.nan, math.nan, math.nan
    m = float(np.mean(a))
    if n == 1:
        return m, math.nan, math.nan
    half = t975(n - 1) * float(np.std(a, ddof=1)) / math.sqrt(n)
    return m, m - half, m + half


def describe(x) -> dict:
    """``{"mean", "median", "std", "ci95": [lo, hi], "n"}`` over the finite values
    (``n_missing``: non-finite values left out)."""
    raw = np.asarray(x, dtype=np.float64).ravel()
    a = raw[np.isfinite(raw)]
    m, lo, hi = mean_ci(a)
    return {
        "mean": _j(m),
        "median": _j(float(np.median(a))) if len(a) else None,
        "std": _j(float(np.std(a, ddof=1))) if len(a) > 1 else None,
        "ci95": [_j(lo), _j(hi)],
        "n": int(len(a)),
        "n_missing": int(len(raw) - len(a)),
    }


def paired(a, b) -> dict:
    """Paired difference ``b - a`` over episodes where both are finite: mean, 95 % t
    interval, the same relative to ``mean(a)`` in %, and the number of pairs."""
    a = np.asarray(a, dtype=np.float64).ravel()
    b = np.asarray(b, dtype=np.float64).ravel()
    ok = np.isfinite(a) & np.isfinite(b)
    d = b[ok] - a[ok]
    m, lo, hi = mean_ci(d)
    ref = float(np.mean(a[ok])) if ok.any() else math.nan
    pct = (lambda v: 100.0 * v / ref if ref not in (0.0,) and math.isfinite(ref) else math.nan)
    return {"n": int(ok.sum()), "diff_mean": m, "diff_lo": lo, "diff_hi": hi,
            "ref_mean": ref, "pct": pct(m), "pct_lo": pct(lo), "pct_hi": pct(hi)}


#: Bootstrap resamples of :func:`robust_paired` and the seed of their generator (fixed: the
#: same episodes give the same intervals).
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


def iqm(x, axis=None):
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``,
    rliable's IQM)."""
    from scipy.stats import trim_mean

    return trim_mean(x, 0.25, axis=axis)


def _improvement(ref, x, axis=-1):
    """Probability that a random episode of ``x`` is lower (better) than a random episode of
    ``ref``, ties counted half: the Mann-Whitney ``U`` of ``(ref, x)`` over ``n m`` (rliable's
    probability of improvement, for a metric where lower is better)."""
    from scipy.stats import mannwhitneyu

    u = mannwhitneyu(ref, x, axis=axis, method="asymptotic").statistic
    return u / (np.shape(ref)[axis] * np.shape(x)[axis])


def robust_paired(ref, x, *, lower_is_better: bool = True, n_resamples: int = BOOTSTRAP_RESAMPLES,
                  seed: int = BOOTSTRAP_SEED) -> dict:
    """The RL community's robust aggregates (Agarwal et al. 2021, "Deep Reinforcement Learning
    at the Edge of the Statistical Precipice", the ``rliable`` library) of ``x`` against ``ref``
    over the episodes where both are finite: the interquartile mean of each and the probability
    of improvement ``P(x < ref)`` (``P(x > ref)`` when not ``lower_is_better``), each with a 95 % percentile bootstrap
    interval (``scipy.stats.bootstrap``, episodes resampled in pairs, ``n_resamples`` draws of
    a generator seeded ``seed``). rliable stratifies its bootstrap by task; a suite is one
    task here, so the stratified bootstrap is this bootstrap over episodes. Values ``None``
    when fewer than two pairs exist."""
    from scipy.stats import bootstrap

    ref = np.asarray(ref, dtype=np.float64).ravel()
    x = np.asarray(x, dtype=np.float64).ravel()
    ok = np.isfinite(ref) & np.isfinite(x)
    r, v = ref[ok], x[ok]
    sign = 1.0 if lower_is_better else -1.0  # P(x > ref) = P(-x < -ref)
    out = {"iqm": None, "iqm_lo": None, "iqm_hi": None, "ref_iqm": None,
           "poi": None, "poi_lo": None, "poi_hi": None}
    if len(r) < 2:
        return out
    out["iqm"], out["ref_iqm"] = _j(float(iqm(v))), _j(float(iqm(r)))
    out["poi"] = _j(float(_improvement(sign * r, sign * v)))

    def stat(a, b, axis=-1):
        return np.stack([iqm(b, axis=axis), _improvement(sign * a, sign * b, axis=axis)])

    if np.ptp(v) == 0 and np.ptp(r) == 0:  # constant data: every resample gives the same values
        out.update(iqm_lo=out["iqm"], iqm_hi=out["iqm"], poi_lo=out["poi"], poi_hi=out["poi"])
        return out
    res = bootstrap((r, v), stat, paired=True, vectorized=True, n_resamples=int(n_resamples),
                    confidence_level=0.95, method="percentile", rng=np.random.default_rng(seed))
    lo, hi = res.confidence_interval
    out.update(iqm_lo=_j(float(lo[0])), iqm_hi=_j(float(hi[0])), poi_lo=_j(float(lo[1])), poi_hi=_j(float(hi[1])))
    return out


def wilson(k: float, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion ``k / n`` (``scipy.stats.binomtest(...)
    .proportion_ci(method="wilson")``; ``k`` is rounded to a whole count)."""
    if n <= 0:
        return math.nan, math.nan
    from scipy.stats import binomtest

    k = min(max(int(round(k)), 0), int(n))
    ci = binomtest(k, int(n)).proportion_ci(confidence_level=0.95, method="wilson")
    return max(0.0, float(ci.low)), min(1.0, float(ci.high))


def _j(v: float):
    """A JSON-safe float (None for NaN/inf)."""
    return float(v) if v is not None and math.isfinite(v) else None
