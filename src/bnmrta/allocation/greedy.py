"""Greedy baseline: priority level by level, always the task whose best free team is best.

It respects Rules I-III by construction and follows Rule VI's spirit (a level is exhausted before
the next starts), but not Rules IV/V or Eq. 6.8 globally: a greedy MR choice can block two SR
tasks. Lazy re-evaluation keeps it near O(T log T) team evaluations.
"""

from __future__ import annotations

import heapq

import numpy as np

from bnmrta.allocation._common import Clock, best_team, team_units
from bnmrta.allocation.problem import AllocationProblem
from bnmrta.allocation.result import Allocation, make_allocation


def solve(problem: AllocationProblem, *, seed: int | None = None,
          time_limit: float | None = None) -> Allocation:
    """Deterministic; `seed` and `time_limit` are accepted for the common interface."""
    del seed, time_limit
    clock = Clock(None)
    free = np.ones(problem.n_robots, dtype=np.bool_)
    teams: dict[int, tuple[int, ...]] = {}
    for level in problem.levels:
        heap: list[tuple[float, int, tuple[int, ...]]] = []
        for t in range(problem.n_tasks):
            if problem.priority[t] == level:
                team = best_team(problem, t, free)
                if team is not None:
                    heap.append((-float(team_units(problem, t, team)), t, team))
        heapq.heapify(heap)
        while heap:
            _, t, team = heapq.heappop(heap)
            if bool(free[list(team)].all()):
                teams[t] = team
                free[list(team)] = False
                continue
            fresh = best_team(problem, t, free)
            if fresh is not None:
                heapq.heappush(heap, (-float(team_units(problem, t, fresh)), t, fresh))
    return make_allocation(problem, teams, solver="greedy", optimal=False,
                           status="heuristic: best free team first, by priority",
                           seconds=clock.elapsed())
