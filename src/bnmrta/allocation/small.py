"""The exact optimum of a small problem by depth-first enumeration in the tie-break's order.

A mission's auctions are tiny (six robots, a few open tasks, few robots above the threshold
for each) and HiGHS's set-up dominates them: a 6 x 4 MILP takes 5-30 ms where trying every
allocation takes well under one. `exact.solve` uses this search when `leaf_bound` says the
enumeration is small (`exact.MAX_LEAVES`); the MILP stays the method for everything else.

Why the answer is the MILP's, tie-break included: the search compares allocations on the first
four parts of `rank_key` (Rule VI counts, Rule IV, Rule V, Eq. 6.8 in integers), kept as
running sums, and replaces its best only on a strict improvement. It walks the tasks in task
order and, for each, its possible teams in lexicographic order of their sorted robot indices
and then "unallocated". For teams of one size that order is the descending order of the task's
block of the 0/1 assignment vector, and an allocated task beats an unallocated one, so leaves
are met in strictly descending `tie_vector` order: the first leaf of the best four parts is the
one with the largest tie vector, that is the maximum of the whole `rank_key`. A subtree is cut
only when its Rule VI counts cannot reach the best's even if every remaining task were
allocated (a strictly smaller first part loses whatever follows).
"""

from __future__ import annotations

import itertools
import math

from bnmrta.allocation.problem import AllocationProblem

Teams = dict[int, tuple[int, ...]]


def _options(problem: AllocationProblem, t: int) -> list[tuple[int, ...]]:
    """Task t's possible teams, best tie-break first (then "unallocated", the empty team)."""
    if not problem.staffable[t]:
        return [()]
    fixed = problem.fixed_team[t]
    if fixed is not None:
        return [fixed, ()]
    pool = [r for r in range(problem.n_robots) if problem.eligible[r, t]]
    return [*itertools.combinations(pool, problem.team_size[t]), ()]


def leaf_bound(problem: AllocationProblem) -> int:
    """An upper bound on the leaves of the search: the product of each task's options.

    >>> p = AllocationProblem.build(["R1", "R2", "R3"], ["T1", "T2"], [[0.9, 0.8]] * 3,
    ...                             teams=[1, 2])
    >>> leaf_bound(p)   # T1: 3 robots or none; T2: 3 pairs or none
    16
    """
    out = 1
    for t in range(problem.n_tasks):
        if problem.staffable[t]:
            fixed = problem.fixed_team[t]
            pool = int(problem.eligible[:, t].sum())
            out *= 2 if fixed is not None else math.comb(pool, problem.team_size[t]) + 1
    return out


def best_teams(problem: AllocationProblem) -> tuple[Teams, int]:
    """The allocation with the largest `rank_key`, and how many leaves the search reached.

    >>> p = AllocationProblem.build(["R1", "R2"], ["T1", "T2"], [[0.6, 0.6], [0.6, 0.6]],
    ...                             teams=[1, 2])
    >>> best_teams(p)[0]   # T2 needs both robots; T1 alone gives the same counts, T2 more value
    {1: (0, 1)}
    """
    n_t = problem.n_tasks
    level_of = {p: i for i, p in enumerate(problem.levels)}
    level = [level_of[problem.priority[t]] for t in range(n_t)]
    options = [_options(problem, t) for t in range(n_t)]
    # the weight of each (task, team) option in Eq. 6.8 integer units
    values = [[sum(problem.weight(r, t) for r in team) for team in opts]
              for t, opts in enumerate(options)]
    # per level, how many tasks from t on could still be allocated
    ahead = [[0] * len(problem.levels) for _ in range(n_t + 1)]
    for t in range(n_t - 1, -1, -1):
        ahead[t] = list(ahead[t + 1])
        if problem.staffable[t]:
            ahead[t][level[t]] += 1

    counts = [0] * len(problem.levels)
    chosen: list[tuple[int, ...]] = [()] * n_t
    busy = [False] * problem.n_robots
    state = [0, 0, 0]          # tasks allocated, robots assigned, Eq. 6.8 units
    best_key: tuple[tuple[int, ...], int, int, int] | None = None
    best: list[tuple[int, ...]] = []
    leaves = 0

    def walk(t: int) -> None:
        nonlocal best_key, best, leaves
        if best_key is not None:
            reach = tuple(c + a for c, a in zip(counts, ahead[t], strict=True))
            if reach < best_key[0]:
                return
        if t == n_t:
            leaves += 1
            key = (tuple(counts), state[0], state[1], state[2])
            if best_key is None or key > best_key:
                best_key, best = key, list(chosen)
            return
        for team, value in zip(options[t], values[t], strict=True):
            if not team:
                walk(t + 1)
                continue
            if any(busy[r] for r in team):
                continue
            for r in team:
                busy[r] = True
            counts[level[t]] += 1
            state[0] += 1
            state[1] += len(team)
            state[2] += value
            chosen[t] = team
            walk(t + 1)
            chosen[t] = ()
            state[2] -= value
            state[1] -= len(team)
            state[0] -= 1
            counts[level[t]] -= 1
            for r in team:
                busy[r] = False

    walk(0)
    return {t: team for t, team in enumerate(best) if team}, leaves
