"""The report's statistics against reference values and simulated data of known calibration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from bnmrta.evaluation.metrics import calibration, paired_difference, success_table, wilson


def test_wilson_matches_the_closed_form_and_stays_in_zero_one() -> None:
    lo, hi = wilson(45, 50)
    # the score interval solved directly: (p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1+z^2/n)
    z, n, p = 1.959963984540054, 50, 0.9
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert (lo, hi) == pytest.approx((c - h, c + h), abs=1e-12)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0, abs=1e-12)
    assert wilson(0, 0) == (0.0, 1.0)
    assert success_table([True, False, True, True]) == (3, 4, 0.75, *wilson(3, 4))


def test_wilson_covers_the_truth_95_percent_of_the_time() -> None:
    """2000 samples of n = 40 at p = 0.3: coverage 0.95 +- 4 standard errors (0.0049 each)."""
    rng = np.random.default_rng(0)
    hits = sum(lo <= 0.3 <= hi for lo, hi in (wilson(int(k), 40)
                                              for k in rng.binomial(40, 0.3, 2000)))
    assert abs(hits / 2000 - 0.95) < 4 * math.sqrt(0.95 * 0.05 / 2000)


def test_paired_difference_is_the_paired_t_interval_and_a_sign_test() -> None:
    a = np.array([0.9, 0.8, 1.0, 0.7, 0.95, 0.85])
    b = np.array([0.8, 0.8, 0.9, 0.75, 0.9, 0.7])
    d = paired_difference(a, b)
    res = stats.ttest_rel(a, b)
    ci = res.confidence_interval(0.95)
    assert (d.n, d.low, d.high) == (6, pytest.approx(ci.low), pytest.approx(ci.high))
    assert d.mean == pytest.approx(float(np.mean(a - b)))
    assert d.p_value == pytest.approx(float(res.pvalue))
    s = paired_difference([1, 1, 1, 1, 0, 1, 1], [0, 0, 0, 1, 0, 1, 0])
    assert (s.a_only, s.b_only) == (4, 0)
    assert s.p_value == pytest.approx(2 * 0.5 ** 4)          # exact two-sided sign test


def test_calibrated_predictions_have_a_small_ece_and_miscalibrated_ones_do_not() -> None:
    """n = 20000 predictions uniform in [0, 1]; ~2000 per bin, so a bin's observed rate has a
    standard error <= 0.011 and the ECE of calibrated outcomes stays below 0.03. Outcomes drawn
    at p^2 are over-predicted by E|p - p^2| ~ 1/6 (less the bins' width effect)."""
    rng = np.random.default_rng(1)
    p = rng.uniform(0, 1, 20000)
    good = calibration(p, rng.random(20000) < p)
    assert good.ece < 0.03
    assert good.brier == pytest.approx(1 / 6, abs=0.01)     # E[p(1-p)] = 1/6
    bad = calibration(p, rng.random(20000) < p ** 2)
    assert 0.14 < bad.ece < 0.19
    assert bad.mean_predicted - bad.observed == pytest.approx(0.5 - 1 / 3, abs=0.015)
    assert sum(bad.bin_count) == 20000 and len(bad.bin_edges) == 11


def test_log_loss_and_the_bins_of_a_tiny_case() -> None:
    c = calibration([0.9, 0.9, 0.1, 0.1], [1, 1, 0, 1], bins=2)
    assert c.log_loss == pytest.approx(-(3 * math.log(0.9) + math.log(0.1)) / 4)
    assert c.bin_predicted == pytest.approx((0.1, 0.9)) and c.bin_observed == (0.5, 1.0)
    with pytest.raises(ValueError):
        calibration([1.2], [1])
