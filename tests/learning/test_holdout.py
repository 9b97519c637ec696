"""`bnmrta.learning.holdout`: the held-out curve is what fitting n updates and scoring the
held-out missions gives, fold by fold, and missions stay whole."""

from __future__ import annotations

import random

import pytest

from bnmrta.learning.em import EMLearner, log_likelihood
from bnmrta.learning.holdout import deal, held_out_curve
from bnmrta.learning.records import Record

TASKS = {"T1": ("driving", "camera"), "T2": ("driving", "arm")}


def _missions(n: int, seed: int) -> list[list[Record]]:
    """n missions of 12 episodes each, outcomes drawn at 0.7 whatever the evidence (so what
    EM learns beyond that from a few missions is noise)."""
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        recs = []
        for _ in range(12):
            task = rng.choice(list(TASKS))
            recs.append(Record(task=task, a=rng.randrange(3), c=True,
                               d=rng.uniform(0.5, 14.0), e=rng.uniform(3.0, 3.9),
                               h=rng.random() < 0.7,
                               skills={s: True for s in TASKS[task]}))
        out.append(recs)
    return out


def test_each_point_of_the_curve_is_a_fit_of_that_many_updates_scored_on_the_held_out_fold(
        ) -> None:
    missions = _missions(9, seed=3)
    curve = held_out_curve(missions, TASKS, EMLearner("expert", max_iter=12), folds=3)
    assert (curve.folds, curve.missions, curve.max_iter) == (3, 9, 12)
    which = deal(9, 3)
    for n in (0, 1, 5, 12):
        total = 0.0
        for fold in range(3):
            train = [r for m, f in zip(missions, which, strict=True) if f != fold for r in m]
            test = [r for m, f in zip(missions, which, strict=True) if f == fold for r in m]
            em = EMLearner("expert", tol=None, max_iter=n).fit(train, TASKS)
            one = log_likelihood(test, TASKS, em.tables_)
            assert curve.per_fold[fold][n] == pytest.approx(one, rel=1e-12)
            total += one
        assert curve.held_out[n] == pytest.approx(total, rel=1e-12)
    assert curve.held_out[curve.best] == max(curve.held_out)


def test_training_to_convergence_on_few_missions_predicts_new_ones_worse_than_stopping_early(
        ) -> None:
    """9 missions of 12 episodes whose outcome ignores the evidence: EM from the expert tables
    first gains (the expert tables expect ~0.9 where 0.7 happens), then fits each fold's
    noise, and the held-out likelihood falls: the chosen count is well short of 200."""
    curve = held_out_curve(_missions(9, seed=11), TASKS, EMLearner("expert", max_iter=200),
                           folds=3)
    assert 0 < curve.best < 100
    assert curve.held_out[curve.best] > curve.held_out[0]
    assert curve.held_out[curve.best] > curve.held_out[200] + 1.0


def test_the_prepared_records_are_the_training_folds_only() -> None:
    missions = _missions(6, seed=5)
    seen: list[int] = []

    def prepare(records: list[Record]) -> list[Record]:
        seen.append(len(records))
        return records

    held_out_curve(missions, TASKS, EMLearner("expert", max_iter=2), folds=3, prepare=prepare)
    assert seen == [4 * 12] * 3


def test_folds_are_dealt_round_robin_and_need_enough_missions() -> None:
    assert deal(5, 2) == [0, 1, 0, 1, 0]
    with pytest.raises(ValueError, match="at least 2 folds"):
        deal(5, 1)
    with pytest.raises(ValueError, match="3 missions cannot fill 4 folds"):
        deal(3, 4)
