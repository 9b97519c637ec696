"""The statistics of a campaign report: proportions with intervals, paired differences,
calibration.

Pure functions of numbers (no files). Conventions:

* a success rate's 95% interval is Wilson's score interval (good at small n and near 0 or 1);
* a paired difference is over missions run under both policies: the mean of the per-mission
  differences with a t interval (n - 1 degrees of freedom), and for success the discordant
  counts (a sign test: exact binomial p-value);
* calibration compares predicted probabilities with 0/1 outcomes: the Brier score (mean squared
  error), the log loss (predictions clipped to [1e-6, 1 - 1e-6]) and the expected calibration
  error over equal-width bins (the bins' |mean predicted - observed| weighted by their counts).

>>> lo, hi = wilson(45, 50)
>>> round(lo, 3), round(hi, 3)
(0.786, 0.957)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

Z95 = 1.959963984540054


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson's score interval of a proportion (0, 1 when n is 0)."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class PairedDifference:
    """Policy A minus policy B over the missions both ran."""

    n: int
    mean: float
    low: float
    high: float
    a_only: int          # missions A succeeded and B did not (for a 0/1 measure)
    b_only: int
    p_value: float       # two-sided: sign test for 0/1, paired t otherwise


def paired_difference(a: ArrayLike, b: ArrayLike, binary: bool | None = None
                      ) -> PairedDifference:
    """Mean of a - b with a 95% t interval; for 0/1 measures the discordant pairs and an exact
    sign-test p-value.

    >>> d = paired_difference([1, 1, 1, 0, 1], [0, 1, 0, 0, 1])
    >>> d.n, d.mean, d.a_only, d.b_only
    (5, 0.4, 2, 0)
    """
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    diff = x - y
    n = len(diff)
    if binary is None:
        binary = bool(np.isin(x, (0.0, 1.0)).all() and np.isin(y, (0.0, 1.0)).all())
    if n == 0:
        return PairedDifference(0, math.nan, math.nan, math.nan, 0, 0, math.nan)
    mean = float(diff.mean())
    if n > 1:
        se = float(diff.std(ddof=1)) / math.sqrt(n)
        t = float(stats.t.ppf(0.975, n - 1))
        low, high = mean - t * se, mean + t * se
    else:
        low = high = mean
    a_only = int(((x > y) if binary else np.zeros(n, dtype=bool)).sum())
    b_only = int(((y > x) if binary else np.zeros(n, dtype=bool)).sum())
    if binary:
        k = a_only + b_only
        p = float(stats.binomtest(a_only, k, 0.5).pvalue) if k else 1.0
    elif n > 1 and float(diff.std(ddof=1)) > 0:
        p = float(stats.ttest_1samp(diff, 0.0).pvalue)
    else:
        p = 1.0 if mean == 0 else 0.0
    return PairedDifference(n, mean, low, high, a_only, b_only, p)


@dataclass(frozen=True)
class Calibration:
    """How well predicted probabilities match outcomes, and the reliability diagram's bins."""

    n: int
    brier: float
    log_loss: float
    ece: float
    mean_predicted: float
    observed: float
    bin_edges: tuple[float, ...]
    bin_predicted: tuple[float, ...]     # NaN for an empty bin
    bin_observed: tuple[float, ...]
    bin_count: tuple[int, ...]


def calibration(predicted: ArrayLike, outcome: ArrayLike, bins: int = 10) -> Calibration:
    """Brier score, log loss and expected calibration error over `bins` equal-width bins.

    >>> c = calibration([0.9, 0.9, 0.1, 0.1], [1, 1, 0, 1], bins=2)
    >>> round(c.brier, 4), round(c.ece, 4), c.bin_count
    (0.21, 0.25, (2, 2))
    """
    p = np.asarray(predicted, dtype=np.float64)
    y = np.asarray(outcome, dtype=np.float64)
    if p.shape != y.shape:
        raise ValueError("predicted and outcome differ in length")
    if np.any((p < 0) | (p > 1)) or not np.all(np.isfinite(p)):
        raise ValueError("predictions must be probabilities in [0, 1]")
    edges = np.linspace(0.0, 1.0, bins + 1)
    n = len(p)
    if n == 0:
        nan = (math.nan,) * bins
        return Calibration(0, math.nan, math.nan, math.nan, math.nan, math.nan,
                           tuple(edges.tolist()), nan, nan, (0,) * bins)
    which = np.clip(np.digitize(p, edges[1:-1], right=False), 0, bins - 1)
    count = np.bincount(which, minlength=bins)
    sum_p = np.bincount(which, weights=p, minlength=bins)
    sum_y = np.bincount(which, weights=y, minlength=bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        bp = np.where(count > 0, sum_p / count, np.nan)
        by = np.where(count > 0, sum_y / count, np.nan)
    ece = float(np.nansum(count * np.abs(bp - by)) / n)
    q = np.clip(p, 1e-6, 1 - 1e-6)
    log_loss = float(-np.mean(y * np.log(q) + (1 - y) * np.log(1 - q)))
    return Calibration(n, float(np.mean((p - y) ** 2)), log_loss, ece, float(p.mean()),
                       float(y.mean()), tuple(edges.tolist()), tuple(bp.tolist()),
                       tuple(by.tolist()), tuple(int(c) for c in count))


def success_table(success: Sequence[bool]) -> tuple[int, int, float, float, float]:
    """(successes, n, rate, 95% low, 95% high)."""
    n = len(success)
    k = int(sum(bool(s) for s in success))
    lo, hi = wilson(k, n)
    return k, n, (k / n if n else math.nan), lo, hi
