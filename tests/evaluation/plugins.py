"""A researcher's own allocator and rate model, loaded by import path in the tests (and the
worked example of docs/evaluation.md): `allocation: tests.evaluation.plugins:solve`,
`rates: tests.evaluation.plugins:model`."""

from __future__ import annotations

import time

import numpy as np

from bnmrta.allocation import Allocation, AllocationProblem
from bnmrta.allocation.result import make_allocation
from bnmrta.evaluation.policies import RateQuery, networks_rates


def solve(problem: AllocationProblem, *, seed: int | None = None,
          time_limit: float | None = None) -> Allocation:
    """Priority first, then the task with the fewest eligible robots; each takes its best free
    robots by rate (a fixed team only when all of it is free)."""
    del seed, time_limit
    t0 = time.perf_counter()
    free = np.ones(problem.n_robots, dtype=bool)
    teams: dict[int, tuple[int, ...]] = {}
    order = sorted(range(problem.n_tasks),
                   key=lambda t: (problem.priority[t], int(problem.eligible[:, t].sum()), t))
    for t in order:
        fixed = problem.fixed_team[t]
        if fixed is not None:
            if fixed and all(free[r] and problem.eligible[r, t] for r in fixed):
                teams[t] = fixed
                free[list(fixed)] = False
            continue
        pool = [r for r in np.argsort(-problem.rates[:, t], kind="stable")
                if free[r] and problem.eligible[r, t]]
        k = problem.team_size[t]
        if len(pool) >= k:
            teams[t] = tuple(int(r) for r in pool[:k])
            free[list(teams[t])] = False
    return make_allocation(problem, teams, solver="fewest-options-first", optimal=False,
                           status="heuristic", seconds=time.perf_counter() - t0)


def model(q: RateQuery) -> np.ndarray:
    """The networks' rate, discounted by travel: a task a minute away counts a third less."""
    travel = np.where(np.isfinite(q.travel), q.travel, 0.0)
    return networks_rates(q) * np.exp(-travel / 150.0)


def broken(problem: AllocationProblem, *, seed: int | None = None,
           time_limit: float | None = None) -> Allocation:
    """Breaks Rule I on purpose: the first robot on every task."""
    del seed, time_limit
    alloc = solve(problem)
    return Allocation(**{**alloc.__dict__, "assignments": {
        t: (problem.robots[0],) for t in problem.tasks}})


def explode(problem: AllocationProblem, *, seed: int | None = None,
            time_limit: float | None = None) -> Allocation:
    """An allocator with a bug: every mission run with it fails with this error."""
    raise RuntimeError("the plug-in allocator exploded")
