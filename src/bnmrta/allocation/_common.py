"""Small pieces the baselines share: best team from the free robots, the deadline."""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from bnmrta.allocation.problem import AllocationProblem


def best_team(problem: AllocationProblem, t: int,
              free: NDArray[np.bool_]) -> tuple[int, ...] | None:
    """Task t's best team among the free robots (Rules I-III), or None if it cannot be staffed.

    A count task takes its k highest bidders (lower robot first on equal bids); an `all:` task
    takes its whole team or nothing.
    """
    if not problem.staffable[t]:
        return None
    fixed = problem.fixed_team[t]
    if fixed is not None:
        return fixed if bool(free[list(fixed)].all()) else None
    cand = np.flatnonzero(free & problem.eligible[:, t])
    k = problem.team_size[t]
    if len(cand) < k:
        return None
    order = np.lexsort((cand, -problem.q[cand, t]))
    return tuple(sorted(int(r) for r in cand[order[:k]]))


def team_units(problem: AllocationProblem, t: int, team: tuple[int, ...]) -> int:
    """The team's share of Eq. 6.8 in exact integer units."""
    return sum(problem.weight(r, t) for r in team)


class Clock:
    """Wall-clock budget; `time_limit=None` means no limit."""

    def __init__(self, time_limit: float | None) -> None:
        self.start = time.perf_counter()
        self.limit = time_limit

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def expired(self) -> bool:
        return self.limit is not None and self.elapsed() >= self.limit
