"""The estimator's parameters, sharing, stopping rules and the table set it produces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bnmrta.core.domain import Task
from bnmrta.core.tables import binary, expert_tables, thesis_as_run_tables
from bnmrta.io.mission_file import load_mission
from bnmrta.io.tables_file import load_tables, save_tables
from bnmrta.learning import EMLearner, Priors, Record, Sharing

from ._oracle import random_case

SK3 = ("driving", "camera", "sensor")


def few_records() -> list[Record]:
    """T1 records in one cost bin and voltage only; some fail, some are not taken."""
    sk = dict.fromkeys(SK3, True)
    return ([Record(task="T1", c=True, d=1.0, e=2.5, h=True, skills=sk)] * 6
            + [Record(task="T1", c=True, d=1.0, e=2.5, h=False, skills=sk)] * 2
            + [Record(task="T1", c=False, d=None, e=2.5, h=False, skills=sk)] * 3)


def test_sharing_is_validated() -> None:
    with pytest.raises(ValueError, match="sharing f: 'k' is not one of"):
        Sharing(f="k")
    with pytest.raises(ValueError, match="sharing k"):
        Sharing(k="all")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="mixes tasks with"):
        EMLearner(sharing=Sharing(g={"T1": "x", "T7": "x"}), max_iter=1).fit(
            [Record(task="T1", d=3.0, e=3.0, h=True), Record(task="T7", d=3.0, e=3.0, h=True)],
            {"T1": SK3, "T7": ("driving", "camera")})
    with pytest.raises(ValueError, match="prior a"):
        Priors(a=(0.5, 0.5, 0.5, 0.5))


def test_shared_f_replaces_task_scopes() -> None:
    case = random_case(3, n_tasks=3, n_records=90)
    em = EMLearner(case.tables, priors=case.priors, sharing=Sharing(f="all"), max_iter=2,
                   tol=None).fit(case.records, case.tasks)
    trained = {r.task for r in case.records}
    assert not any(t in em.tables_.f for t in trained)
    assert not np.allclose(em.tables_.f["*"], case.tables.f["*"])
    assert all(em.tables_.f_for(t) is em.tables_.f["*"] for t in trained)


def test_rows_without_counts_keep_their_values_and_the_clamp() -> None:
    init = expert_tables()
    em = EMLearner(init, max_iter=1, tol=None).fit(few_records(), {"T1": SK3})
    f = em.tables_.f["T1"]
    assert f[0, 0, 0] != init.f["*"][0, 0, 0]            # the one (D, E) cell seen was learned
    mask = np.ones((15, 3), dtype=bool)
    mask[:, 0] = False                                   # E = 2-3 V only: D spreads via C=No
    assert np.array_equal(f[mask], init.f["*"][mask])    # the unseen cells kept their values
    h = em.tables_.h["*"]
    assert (h[1, ..., 0] == 1e-16).all()                 # never H=Yes without C=Yes: clamped
    em0 = EMLearner(init, max_iter=1, tol=None, clamp=0.0).fit(few_records(), {"T1": SK3})
    assert (em0.tables_.h["*"][1, ..., 0] == 0.0).all()


def test_stopping_rules_and_callback(thesis_records: list[Record],
                                     ch9_tasks: list[Task]) -> None:
    seen: list[tuple[int, float]] = []
    em = EMLearner(thesis_as_run_tables(), tol=1e-3, max_iter=50).fit(
        thesis_records, ch9_tasks, callback=lambda n, ll: seen.append((n, ll)))
    ll = em.log_likelihood_
    assert em.stop_reason_ == "tol" and em.converged_
    assert (ll[-2] - ll[-3]) / abs(ll[-3]) < 1e-3 <= (ll[-3] - ll[-4]) / abs(ll[-4])
    assert seen == list(enumerate(ll[:-1], start=1))
    capped = EMLearner(thesis_as_run_tables(), until_ll=0.0, tol=None, max_iter=3).fit(
        thesis_records, ch9_tasks)
    assert (capped.n_iter_, capped.stop_reason_, capped.converged_) == (3, "max_iter", False)
    none = EMLearner(thesis_as_run_tables(), max_iter=0).fit(thesis_records, ch9_tasks)
    assert none.n_iter_ == 0 and len(none.log_likelihood_) == 1
    with pytest.raises(ValueError, match="max_iter"):
        EMLearner(max_iter=-1).fit(thesis_records, ch9_tasks)


def test_unknown_tasks(thesis_records: list[Record], ch9_tasks: list[Task]) -> None:
    recs = [*few_records(), Record(task="T99", d=1.0, e=3.0, h=True)]
    with pytest.raises(ValueError, match="record 12: task 'T99' is not one of the tasks"):
        EMLearner(max_iter=1).fit(recs, ch9_tasks)
    em = EMLearner(max_iter=1, unknown_tasks="ignore").fit(recs, ch9_tasks)
    assert (em.n_ignored_, em.n_records_, em.n_patterns_) == (1, 11, 3)
    with pytest.raises(ValueError, match="no records"):
        EMLearner(max_iter=1, unknown_tasks="ignore").fit(recs[-1:], ch9_tasks)


def test_impossible_records_are_named() -> None:
    impossible = expert_tables().with_tables(h={"*": binary(np.zeros((2, 2, 2)))})
    with pytest.raises(ValueError, match="task T1: a record has probability 0"):
        EMLearner(impossible, max_iter=1).fit(few_records(), {"T1": SK3})


def test_learned_set_is_a_file_missions_load(thesis_fit: EMLearner, tmp_path: Path) -> None:
    out = tmp_path / "tables" / "learned.yaml"
    save_tables(thesis_fit.tables_, out)
    mission = tmp_path / "m.yaml"
    mission.write_text(
        "name: uses-learned\ncpts: tables/learned.yaml\n"
        "robots:\n  - {id: R1, skills: [driving, camera, sensor], battery: 3.3, "
        "position: [10, 5]}\n"
        "tasks:\n  - {id: T1, skills: [driving, camera, sensor], target: [20, 35]}\n")
    m = load_mission(mission)
    ts = load_tables(m.cpts, base_dir=m.extra["base_dir"])
    assert ts.normalised and ts.name == "trained"
    for t in ("T1", "T7"):
        np.testing.assert_allclose(ts.f_for(t), thesis_fit.tables_.f_for(t), rtol=0, atol=1e-15)
    np.testing.assert_allclose(ts.g["k=3"], thesis_fit.tables_.g["k=3"], rtol=0, atol=1e-15)
    assert ts.meta["iterations"] == 26 and ts.meta["records"] == 9039
    assert ts.meta["initial_tables"] == "thesis-as-run"
    assert ts.meta["sharing"] == {"F": "task", "G": "k", "H": "all", "C": "fixed",
                                  "D": "fixed", "K": "fixed"}


def test_parameters_scikit_learn_style() -> None:
    em = EMLearner("expert", tol=None, max_iter=5)
    assert em.get_params()["max_iter"] == 5 and em.get_params()["init"] == "expert"
    assert em.set_params(max_iter=1) is em and em.max_iter == 1
    with pytest.raises(ValueError, match="no parameter 'iterations'"):
        em.set_params(iterations=3)
    assert repr(em) == "EMLearner(init='expert', until_ll=None, tol=None, max_iter=1)"
    em.fit(few_records(), {"T1": SK3})
    assert em.n_iter_ == 1 and em.tables_.name == "trained"
    assert not hasattr(EMLearner(), "tables_")  # learned attributes exist only after fit
