"""The small-problem enumeration returns HiGHS's optimum, tie-break included.

`exact.solve` enumerates problems with at most `exact.MAX_LEAVES` allocations to try; each
random problem is solved both ways, the enumeration and the MILP stages on HiGHS (the
enumeration switched off), and everything the allocation reports must agree.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bnmrta.allocation import AllocationProblem, exact, small
from bnmrta.allocation.result import Allocation, rank_key

from .conftest import RATE_POOL, random_problems

SETTINGS = settings(max_examples=300, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


def _milp(problem: AllocationProblem, *, by_level: bool = False) -> Allocation:
    """The exact solver with the enumeration off (and, `by_level`, Rule VI counted level by
    level instead of in one weighted solve)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(exact, "MAX_LEAVES", -1)
        if by_level:
            mp.setattr(exact, "MAX_WEIGHTED_OBJECTIVE", 1)
        return exact.solve(problem)


def _agree(problem: AllocationProblem, *, by_level: bool = False) -> bool:
    """Both ways agree; False when the problem is too big for the enumeration (not compared)."""
    if small.leaf_bound(problem) > exact.MAX_LEAVES:
        return False
    got = exact.solve(problem)
    want = _milp(problem, by_level=by_level)
    assert got.optimal and want.optimal
    assert got.teams == want.teams
    assert got.key == want.key == rank_key(problem, got.teams)
    assert got.assignments == want.assignments
    assert got.objective == want.objective
    return "enumerated" in got.status


@st.composite
def mission_problems(draw: st.DrawFn) -> AllocationProblem:
    """Auctions like a mission's: 6 robots, 1-7 open tasks, SR and MR (2-3 robots) and `all:`,
    three priorities, rates from a small pool (ties) and the mission threshold."""
    n_r, n_t = 6, draw(st.integers(1, 7))
    robots = [f"R{i + 1}" for i in range(n_r)]
    rates = np.array(draw(st.lists(st.sampled_from(RATE_POOL), min_size=n_r * n_t,
                                   max_size=n_r * n_t))).reshape(n_r, n_t)
    teams: list[int | list[str]] = []
    for _ in range(n_t):
        kind = draw(st.sampled_from(["sr", "sr", "sr", "mr", "all"]))
        teams.append(1 if kind == "sr" else draw(st.integers(2, 3)) if kind == "mr" else
                     robots[:draw(st.integers(1, 3))])
    prios = draw(st.lists(st.integers(0, 2), min_size=n_t, max_size=n_t))
    return AllocationProblem.build(robots, [f"T{j + 1}" for j in range(n_t)], rates, teams,
                                   prios, threshold=draw(st.sampled_from([0.05, 0.3, 0.5])))


@SETTINGS
@given(random_problems())
def test_random_instances(problem: AllocationProblem) -> None:
    _agree(problem)


@SETTINGS
@given(mission_problems())
def test_mission_sized_auctions(problem: AllocationProblem) -> None:
    _agree(problem)


@settings(max_examples=100, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(random_problems())
def test_against_level_by_level_counting(problem: AllocationProblem) -> None:
    _agree(problem, by_level=True)


def test_the_samples_exercise_the_enumeration() -> None:
    # The comparisons above mean something only if most samples are small enough to enumerate
    # and reach the MILP stages the other way (not the assignment fast path): counted on 200.
    rng = np.random.default_rng(0)
    enumerated = 0
    for _ in range(200):
        n_t = int(rng.integers(2, 8))
        rates = rng.choice(RATE_POOL, size=(6, n_t))
        teams = rng.choice([1, 1, 2, 3], size=n_t).tolist()
        problem = AllocationProblem.build([f"R{i}" for i in range(6)],
                                          [f"T{j}" for j in range(n_t)], rates, teams,
                                          rng.integers(0, 3, size=n_t).tolist(), threshold=0.3)
        enumerated += _agree(problem)
    assert enumerated >= 100


def test_equal_robots_and_tasks_follow_robot_order() -> None:
    # Every allocation of 6 equal robots to 4 equal tasks of 2 ties: T1-T3 get (R1, R2),
    # (R3, R4), (R5, R6), as the MILP's tie-break says.
    problem = AllocationProblem.build([f"R{i + 1}" for i in range(6)],
                                      [f"T{j + 1}" for j in range(4)], np.full((6, 4), 0.5),
                                      teams=[2, 2, 2, 2])
    assert _agree(problem)
    assert exact.solve(problem).assignments == {"T1": ("R1", "R2"), "T2": ("R3", "R4"),
                                                "T3": ("R5", "R6")}


def test_big_problems_stay_on_the_milp() -> None:
    rng = np.random.default_rng(1)
    problem = AllocationProblem.build([f"R{i}" for i in range(12)], [f"T{j}" for j in range(9)],
                                      rng.uniform(0.1, 0.9, (12, 9)), teams=[2] * 9)
    assert small.leaf_bound(problem) > exact.MAX_LEAVES
    assert "enumerated" not in exact.solve(problem).status
