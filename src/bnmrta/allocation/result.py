"""The Selection Stage's output, with the numbers a reader needs to trust or compare it."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from bnmrta.allocation.problem import AllocationProblem
from bnmrta.core.domain import Priority

#: The lexicographic order of docs/reproducing.md §3.2, as a comparable tuple: allocated tasks per
#: priority (highest first, Rule VI), allocated tasks (Rule IV), assigned robots (Rule V), Eq. 6.8
#: on the integer grid, then the tie-break vector (larger is better, see `tie_vector`).
RankKey = tuple[tuple[int, ...], int, int, int, tuple[int, ...]]


@dataclass(frozen=True)
class Allocation:
    """An allocation and its certificate.

    `objective` is Eq. 6.8 on the given rates; `tasks_by_priority` maps each priority rank to the
    number of its tasks allocated (Rule VI), `tasks_allocated` is Rule IV's count and
    `robots_assigned` Rule V's. `optimal` is true only when the solver proved that no allocation
    is better under the whole order, tie-break included; otherwise `gap` bounds how much Eq. 6.8
    could still improve (None when not even the rule counts are proven).

    >>> from bnmrta.allocation import AllocationProblem, solve
    >>> p = AllocationProblem.build(["R1", "R2", "R3"], ["T1", "T2"],
    ...                             [[0.9, 0.8], [0.85, 0.1], [0.6, 0.04]],
    ...                             teams=[1, 2], priorities=[0, 1])
    >>> a = solve(p)
    >>> a.assignments, round(a.objective, 6)
    ({'T1': ('R3',), 'T2': ('R1', 'R2')}, 1.05)
    >>> a.tasks_by_priority, a.tasks_allocated, a.robots_assigned, a.unassigned_robots
    ({0: 1, 1: 1}, 2, 3, ())
    >>> a.to_json_dict()["rules"]["VI_tasks_by_priority"]   # the `bnmrta allocate --json` names
    {'high': 1, 'medium': 1}
    """

    assignments: dict[str, tuple[str, ...]]
    unassigned_robots: tuple[str, ...]
    unallocated_tasks: tuple[str, ...]
    objective: float
    tasks_by_priority: dict[int, int]
    tasks_allocated: int
    robots_assigned: int
    optimal: bool
    gap: float | None
    solver: str
    status: str
    seconds: float
    key: RankKey
    teams: dict[int, tuple[int, ...]]

    def to_json_dict(self) -> dict[str, Any]:
        """The `bnmrta allocate --json` document."""
        return {
            "assignments": {t: list(rs) for t, rs in self.assignments.items()},
            "unassigned_robots": list(self.unassigned_robots),
            "unallocated_tasks": list(self.unallocated_tasks),
            "objective": self.objective,
            "optimal": self.optimal,
            "gap": self.gap,
            "rules": {
                "VI_tasks_by_priority": {_PRIORITY_NAMES.get(p, str(p)): n
                                         for p, n in self.tasks_by_priority.items()},
                "IV_tasks_allocated": self.tasks_allocated,
                "V_robots_assigned": self.robots_assigned,
            },
            "solver": self.solver,
            "status": self.status,
            "seconds": self.seconds,
        }


_PRIORITY_NAMES = {p.rank: p.value for p in Priority}


def tie_vector(problem: AllocationProblem, teams: Mapping[int, Sequence[int]]) -> tuple[int, ...]:
    """The tie-break as a comparable tuple: larger is better.

    Among allocations equal under Rules VI, IV, V and Eq. 6.8, the chosen one has the
    lexicographically largest 0/1 assignment vector in task-major, robot-minor order: task by
    task in task order, an allocated task beats an unallocated one and, between two teams of the
    same size, the one whose lowest differing robot comes first wins (Table 8.13: Robots 1+2 beat
    2+6; Table 8.14: Robot 4 beats Robot 5). The vector is returned sparsely as the negated
    positions of its ones, in order, which compares the same way.
    """
    n_r = problem.n_robots
    return tuple(sorted((-(t * n_r + r) for t, team in teams.items() for r in team),
                        reverse=True))


def exact_value(problem: AllocationProblem, teams: Mapping[int, Sequence[int]]) -> int:
    """Eq. 6.8 in integer units of 1 / (scale * lcm): exact, so ties are ties."""
    return sum(problem.weight(r, t) for t, team in teams.items() for r in team)


def rank_key(problem: AllocationProblem, teams: Mapping[int, Sequence[int]]) -> RankKey:
    """The whole order as one tuple; of two allocations, the larger key is the better."""
    by_level = {p: 0 for p in problem.levels}
    for t, team in teams.items():
        if team:
            by_level[problem.priority[t]] += 1
    n_tasks = sum(1 for team in teams.values() if team)
    n_robots = sum(len(team) for team in teams.values())
    return (tuple(by_level[p] for p in problem.levels), n_tasks, n_robots,
            exact_value(problem, teams), tie_vector(problem, teams))


def make_allocation(problem: AllocationProblem, teams: Mapping[int, Sequence[int]], *,
                    solver: str, optimal: bool, status: str, seconds: float,
                    gap: float | None = None) -> Allocation:
    """Check Rules I-III and compute every reported number from the teams alone."""
    clean = {int(t): tuple(sorted(int(r) for r in team)) for t, team in teams.items() if team}
    problem.check(clean)
    ordered = dict(sorted(clean.items()))
    busy = {r for team in ordered.values() for r in team}
    objective = 0.0
    for t, team in ordered.items():
        objective += float(sum(problem.rates[r, t] for r in team)) / len(team)
    key = rank_key(problem, ordered)
    return Allocation(
        assignments={problem.tasks[t]: tuple(problem.robots[r] for r in team)
                     for t, team in ordered.items()},
        unassigned_robots=tuple(r for i, r in enumerate(problem.robots) if i not in busy),
        unallocated_tasks=tuple(t for i, t in enumerate(problem.tasks) if i not in ordered),
        objective=objective,
        tasks_by_priority=dict(zip(problem.levels, key[0], strict=True)),
        tasks_allocated=key[1],
        robots_assigned=key[2],
        optimal=optimal,
        gap=0.0 if optimal else gap,
        solver=solver,
        status=status,
        seconds=seconds,
        key=key,
        teams=ordered,
    )
