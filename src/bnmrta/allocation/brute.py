"""Brute-force enumeration of every allocation: the oracle the exact solver is tested against.

It shares nothing with the MILP but `rank_key`, the written-down order, so agreement on random
instances checks the encoding of the rules, the weights and the tie-break. Usable on tiny
instances (a handful of robots and tasks); it refuses beyond `max_allocations`.
"""

from __future__ import annotations

import itertools
import time

from bnmrta.allocation.problem import AllocationProblem
from bnmrta.allocation.result import Allocation, RankKey, make_allocation, rank_key

MAX_ALLOCATIONS = 5_000_000


def solve(problem: AllocationProblem, *, seed: int | None = None,
          time_limit: float | None = None,
          max_allocations: int = MAX_ALLOCATIONS) -> Allocation:
    """The best allocation under the full order, by trying all of them (seed is unused)."""
    del seed
    start = time.perf_counter()
    candidates: list[list[tuple[int, ...]]] = []
    for t in range(problem.n_tasks):
        options: list[tuple[int, ...]] = [()]
        if problem.staffable[t]:
            fixed = problem.fixed_team[t]
            if fixed is not None:
                options.append(fixed)
            else:
                pool = [r for r in range(problem.n_robots) if problem.eligible[r, t]]
                options.extend(itertools.combinations(pool, problem.team_size[t]))
        candidates.append(options)

    best_key: RankKey | None = None
    best: dict[int, tuple[int, ...]] = {}
    count = 0
    chosen: dict[int, tuple[int, ...]] = {}
    busy: set[int] = set()

    def walk(t: int) -> None:
        nonlocal best_key, best, count
        if t == problem.n_tasks:
            count += 1
            if count > max_allocations:
                raise ValueError(f"brute force: more than {max_allocations} allocations; "
                                 f"use the exact solver")
            if time_limit is not None and time.perf_counter() - start > time_limit:
                raise TimeoutError("brute force: time limit reached")
            key = rank_key(problem, chosen)
            if best_key is None or key > best_key:
                best_key, best = key, dict(chosen)
            return
        for team in candidates[t]:
            if busy.isdisjoint(team):
                if team:
                    chosen[t] = team
                    busy.update(team)
                walk(t + 1)
                if team:
                    del chosen[t]
                    busy.difference_update(team)

    walk(0)
    return make_allocation(problem, best, solver="brute", optimal=True,
                           status=f"optimal: enumerated {count} allocations",
                           seconds=time.perf_counter() - start)
