"""Statistics of the harness: 95 % t intervals of means, paired differences, Wilson
intervals of rates. Quantiles and the Wilson interval come from :mod:`scipy.stats`.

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
