"""Small, dependency-free statistics for the harness: t intervals, paired differences,
Wilson intervals for rates (numpy only, no scipy).

Every function ignores non-finite values (for ``converge_time``, NaN means "never
converged"; its count is reported separately)."""

from __future__ import annotations

import math

import numpy as np

# two-sided 95 % quantiles of Student's t, df = 1..30
_T975 = (12.706205, 4.302653, 3.182446, 2.776445, 2.570582, 2.446912, 2.364624, 2.306004,
         2.262157, 2.228139, 2.200985, 2.178813, 2.160369, 2.144787, 2.131450, 2.119905,
         2.109816, 2.100922, 2.093024, 2.085963, 2.079614, 2.073873, 2.068658, 2.063899,
         2.059539, 2.055529, 2.051831, 2.048407, 2.045230, 2.042272)
_Z975 = 1.959963984540054


def t975(df: int) -> float:
    """The 97.5 % quantile of Student's t with ``df`` degrees of freedom (table up to 30,
    then the Cornish-Fisher expansion, accurate to about 1e-5)."""
    if df < 1:
        return math.nan
    if df <= 30:
        return _T975[df - 1]
    z = _Z975
    g1 = (z**3 + z) / 4
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384
    return z + g1 / df + g2 / df**2 + g3 / df**3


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
    """95 % Wilson score interval of a proportion ``k / n``."""
    if n <= 0:
        return math.nan, math.nan
    z = _Z975
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def _j(v: float):
    """A JSON-safe float (None for NaN/inf)."""
    return float(v) if v is not None and math.isfinite(v) else None
