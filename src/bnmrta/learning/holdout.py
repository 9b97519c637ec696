"""How many EM updates to make, chosen on missions the training did not see.

EM raises the training records' log-likelihood at every update until it converges, but past
some point it fits the training missions' accidents (a few failures under a rare combination of
evidence) and predicts new missions worse. `held_out_curve` measures that: the missions are dealt
into `folds` folds; for each fold, EM learns from the other folds' missions and every update's
tables are scored by the log-likelihood of the fold's own records; the curve is the sum over the
folds, for 0 (the initial tables), 1, ..., `max_iter` updates. `best` is the count where it is
highest (the smallest such count on a tie). A mission's records stay together in one fold:
records of one mission share its world (its robots' hidden conditions, its map), so splitting
them would score the tables on what they were trained on.

Only the choice of the count uses the folds; the tables a user gets are then learned from every
record with that many updates (`bnmrta train --holdout K`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from bnmrta.core.tables import TableSet
from bnmrta.learning.em import EMLearner, TaskSpec, log_likelihood, task_skills
from bnmrta.learning.records import Record

#: Prepares a fold's training records (e.g. the augmentation `bnmrta train --augment` adds);
#: held-out records are scored as recorded.
Prepare = Callable[[list[Record]], list[Record]]


@dataclass(frozen=True)
class HoldoutCurve:
    """Held-out log-likelihood after 0, 1, ..., max_iter updates (index = updates)."""

    folds: int
    missions: int
    held_out: tuple[float, ...]
    per_fold: tuple[tuple[float, ...], ...]
    best: int

    @property
    def max_iter(self) -> int:
        return len(self.held_out) - 1


def deal(missions: int, folds: int) -> list[int]:
    """The fold of each mission: round robin in the order given (deterministic, sizes differ
    by at most one).

    >>> deal(7, 3)
    [0, 1, 2, 0, 1, 2, 0]
    """
    if folds < 2:
        raise ValueError(f"at least 2 folds are needed, not {folds}")
    if missions < folds:
        raise ValueError(f"{missions} missions cannot fill {folds} folds")
    return [i % folds for i in range(missions)]


def held_out_curve(missions: Sequence[Sequence[Record]], tasks: TaskSpec, learner: EMLearner,
                   folds: int = 5, *, prepare: Prepare | None = None,
                   on_fold: Callable[[int], None] | None = None) -> HoldoutCurve:
    """Score `learner`'s updates 0..`learner.max_iter` on held-out missions (module doc).

    `missions` holds each mission's records; `learner` gives the initial tables, the sharing,
    the priors and the number of updates to try (its tolerance and threshold are not used:
    every count up to `max_iter` is scored); `on_fold(n)` follows each fold done.

    Six missions of one task, each with four successes and one failure at 3-6 s, 3.3 V:
    the initial tables (expert: 0.9 at that cost) predict such missions worse than one update,
    and every later update moves towards the training's 0.8 only slightly:

    >>> sk = {"driving": True, "camera": True}
    >>> ok = Record(task="T1", c=True, d=4.0, e=3.3, h=True, skills=sk)
    >>> bad = Record(task="T1", c=True, d=4.0, e=3.3, h=False, skills=sk)
    >>> curve = held_out_curve([[ok] * 4 + [bad]] * 6, {"T1": ("driving", "camera")},
    ...                        EMLearner("expert", max_iter=4), folds=3)
    >>> curve.best > 0, len(curve.held_out), len(curve.per_fold[0])
    (True, 5, 5)
    """
    which = deal(len(missions), folds)
    spec = task_skills(tasks)
    per_fold: list[tuple[float, ...]] = []
    for fold in range(folds):
        train = [r for m, f in zip(missions, which, strict=True) if f != fold for r in m]
        test = [r for m, f in zip(missions, which, strict=True) if f == fold for r in m]
        if prepare is not None:
            train = prepare(train)
        per_fold.append(_fold_scores(train, test, spec, learner))
        if on_fold is not None:
            on_fold(fold + 1)
    total = tuple(sum(col) for col in zip(*per_fold, strict=True))
    best = max(range(len(total)), key=lambda n: (total[n], -n))
    return HoldoutCurve(folds, len(missions), total, tuple(per_fold), best)


def _fold_scores(train: list[Record], test: list[Record], tasks: dict[str, tuple[str, ...]],
                 learner: EMLearner) -> tuple[float, ...]:
    """The held-out records' log-likelihood under the initial tables and after each update."""
    params: dict[str, Any] = {**learner.get_params(), "tol": None, "until_ll": None,
                              "unknown_tasks": "ignore"}
    em = EMLearner(**params)
    known = [r for r in test if r.task in tasks]
    scores = [log_likelihood(known, tasks, learner.initial_tables(), learner.priors)]

    def score(n: int, tables: TableSet) -> None:
        scores.append(log_likelihood(known, tasks, tables, learner.priors))

    em.fit(train, tasks, on_tables=score)
    return tuple(scores)

