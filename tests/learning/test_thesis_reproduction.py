"""Chapter 10 digit for digit: Eq. 10.1, Appendix C, Tables 10.1-10.10 and the log-likelihoods."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from bnmrta.core.domain import Task
from bnmrta.core.tables import thesis_as_run_tables
from bnmrta.io.tables_file import load_tables
from bnmrta.learning import EMLearner, Record, hidden_posteriors, log_likelihood

from .conftest import DATA

TASKS = [f"T{n}" for n in range(1, 8)]


def test_eq_10_1_posterior_of_f(thesis_records: list[Record], ch9_tasks: list[Task]) -> None:
    """Eq. 10.1-10.3 for case d_{1-1}: Pr(F=Y | d) = 0.999379, D and E certain."""
    d11 = thesis_records[0]
    assert (d11.task, d11.d, d11.e, d11.h) == ("T1", 5.828, 4.1, True)
    (post,) = hidden_posteriors([d11], ch9_tasks, thesis_as_run_tables())
    assert post["F"][0] == pytest.approx(0.999379, abs=5e-7)
    assert post["D"][1] == pytest.approx(1.0) and post["C"][0] == pytest.approx(1.0)
    assert post["H"][0] == pytest.approx(1.0)
    assert 0.99 < post["K[driving]"][0] < 1.0 and 0.99 < post["G"][0] < 1.0


def test_appendix_c_after_one_iteration(thesis_records: list[Record],
                                        ch9_tasks: list[Task]) -> None:
    em = EMLearner(thesis_as_run_tables(), max_iter=1, tol=None).fit(thesis_records, ch9_tasks)
    ts = em.tables_
    assert em.n_iter_ == 1
    # Eqs. 10.4-10.7 as printed
    assert ts.f["T1"][1, 2, 0] == pytest.approx(0.8747023052, abs=1e-10)
    assert ts.g["k=2"][0, 0, 0, 0] == pytest.approx(0.9856118613, abs=1e-10)
    assert ts.g["k=3"][0, 0, 0, 0, 0] == pytest.approx(0.9765505897, abs=1e-10)
    assert ts.h["*"][0, 0, 0, 0] == pytest.approx(0.9890817593, abs=1e-10)
    c = yaml.safe_load((DATA / "appendix_c.yaml").read_text())
    for t in TASKS:
        np.testing.assert_allclose(ts.f[t][..., 0], c["F"][t], rtol=0, atol=1e-9, err_msg=t)
    np.testing.assert_allclose(ts.g["k=2"][..., 0], c["G"]["k=2"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ts.g["k=3"][..., 0], c["G"]["k=3"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ts.h["*"][..., 0], c["H"], rtol=0, atol=1e-9)
    # the faulty first H table is gone: every row sums to one
    assert ts.normalised and np.allclose(ts.h["*"].sum(axis=-1), 1.0)


def test_tables_10_1_to_10_10_after_26_iterations(thesis_fit: EMLearner) -> None:
    trained = load_tables("thesis-trained")
    ts = thesis_fit.tables_
    assert thesis_fit.n_iter_ == 26 and thesis_fit.stop_reason_ == "until_ll"
    for t in TASKS:
        np.testing.assert_allclose(ts.f_for(t), trained.f_for(t), rtol=0, atol=1e-9, err_msg=t)
    np.testing.assert_allclose(ts.g["k=2"], trained.g["k=2"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ts.g["k=3"], trained.g["k=3"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ts.h["*"], trained.h["*"], rtol=0, atol=1e-9)
    # the clamp: Table 10.9's floor and ceiling
    assert ts.g["k=3"][0, 1, 1, 1, 0] == 1e-16
    assert ts.g["k=3"][0, 0, 0, 0, 0] == 1.0 - 1e-16
    # the tables not learned are the initial ones
    init = thesis_as_run_tables()
    assert np.array_equal(ts.c, init.c) and np.array_equal(ts.d, init.d)
    assert all(np.array_equal(ts.k[s], init.k[s]) for s in init.k)


def test_log_likelihoods(thesis_fit: EMLearner, thesis_records: list[Record],
                         ch9_tasks: list[Task]) -> None:
    ll = thesis_fit.log_likelihood_
    assert len(ll) == 27
    assert ll[0] == pytest.approx(-62368.8, abs=0.1)
    assert ll[24] < -55860.0 <= ll[25]  # the 26th E-step is the first above the threshold
    assert ll[25] == pytest.approx(-55856.85, abs=0.1)
    assert ll[26] == pytest.approx(-55852.5, abs=0.1)
    assert np.all(np.diff(ll) > 0)
    assert log_likelihood(thesis_records, ch9_tasks, thesis_fit.tables_) == pytest.approx(ll[26])
    assert thesis_fit.score(thesis_records, ch9_tasks) == pytest.approx(ll[26])
    assert (thesis_fit.n_records_, thesis_fit.n_patterns_) == (9039, 2580)


def test_log_likelihood_at_30_iterations_and_at_the_fixed_point(
        thesis_records: list[Record], ch9_tasks: list[Task]) -> None:
    em = EMLearner(thesis_as_run_tables(), max_iter=2000, tol=1e-12).fit(thesis_records,
                                                                         ch9_tasks)
    ll = em.log_likelihood_
    assert ll[30] == pytest.approx(-55841.8, abs=0.1)
    assert ll[-1] == pytest.approx(-55838.4, abs=0.1)
    assert em.stop_reason_ == "tol" and em.converged_
    assert np.all(np.diff(ll) >= -1e-9)
    # Past 26 iterations the tables move on: P(H=Y|C=Y,F=N,G=Y) goes from 0.0285 to ~0.
    assert em.tables_.h["*"][0, 1, 0, 0] < 1e-6
