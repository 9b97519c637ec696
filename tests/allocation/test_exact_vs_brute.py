"""The exact solver equals brute-force enumeration on random instances, allocation included."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bnmrta.allocation import AllocationProblem, brute, exact
from bnmrta.allocation.result import rank_key

from .conftest import random_problems

SETTINGS = settings(max_examples=120, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


def _same(problem: AllocationProblem) -> None:
    got = exact.solve(problem)
    want = brute.solve(problem)
    assert got.optimal
    assert got.teams == want.teams
    assert got.key == want.key
    assert got.assignments == want.assignments
    assert got.objective == want.objective
    assert rank_key(problem, got.teams) == got.key


@SETTINGS
@given(random_problems())
def test_mixed_instances(problem: AllocationProblem) -> None:
    _same(problem)


@SETTINGS
@given(random_problems(single_robot=True))
def test_single_robot_instances(problem: AllocationProblem) -> None:
    # Mostly the assignment fast path with its dual certificate, ties included.
    _same(problem)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.integers(1, 7), st.integers(1, 5), st.integers(0, 2**32 - 1))
def test_near_ties_one_unit_apart(n_r: int, n_t: int, seed: int) -> None:
    # Rates 1e-6 apart (one unit of the default grid) must be told apart exactly, and rates
    # 1e-7 apart are equal on it and go to the robot-order tie-break.
    rng = np.random.default_rng(seed)
    base = rng.choice([0.4, 0.5], size=(n_r, n_t))
    rates = base + rng.integers(0, 3, size=(n_r, n_t)) * rng.choice([1e-6, 1e-7])
    teams = rng.choice([1, 1, 2], size=n_t).tolist()
    prios = rng.integers(0, 2, size=n_t).tolist()
    problem = AllocationProblem.build([f"R{i}" for i in range(n_r)],
                                      [f"T{j}" for j in range(n_t)], rates, teams, prios)
    _same(problem)


def test_identical_robots_everywhere() -> None:
    # Every allocation of 5 equal robots to 4 equal SR tasks ties; robot order decides.
    problem = AllocationProblem.build([f"R{i + 1}" for i in range(5)],
                                      [f"T{j + 1}" for j in range(4)], np.full((5, 4), 0.5))
    got = exact.solve(problem)
    assert got.assignments == {"T1": ("R1",), "T2": ("R2",), "T3": ("R3",), "T4": ("R4",)}
    assert got.unassigned_robots == ("R5",)


def test_tie_across_task_sets_prefers_the_earlier_task() -> None:
    # One robot, two SR tasks of the same priority and rate: Task 1 wins the tie.
    problem = AllocationProblem.build(["R1"], ["T1", "T2"], [[0.6, 0.6]])
    assert exact.solve(problem).assignments == {"T1": ("R1",)}
    problem = AllocationProblem.build(["R1"], ["T1", "T2"], [[0.6, 0.6]], priorities=[1, 0])
    assert exact.solve(problem).assignments == {"T2": ("R1",)}


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(problem=random_problems())
def test_level_by_level_counting_equals_the_weighted_solve(
        problem: AllocationProblem, monkeypatch: pytest.MonkeyPatch) -> None:
    # Large instances count Rule VI level by level (the weights would exceed 2**31); force it.
    monkeypatch.setattr(exact, "MAX_WEIGHTED_OBJECTIVE", 1)
    _same(problem)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.integers(0, 6), min_size=1, max_size=4), st.integers(1, 12),
       st.data())
def test_count_weights_preserve_the_lexicographic_order(sizes: list[int], n_robots: int,
                                                        data: st.DataObject) -> None:
    # The proof in `_count_weights`, checked: weighted sums order (counts, robots) like tuples.
    tasks = [f"T{j}" for j in range(sum(sizes))]
    prios = [level for level, n in enumerate(sizes) for _ in range(n)]
    if not tasks:
        return
    problem = AllocationProblem.build([f"R{i}" for i in range(n_robots)], tasks,
                                      np.full((n_robots, len(tasks)), 0.5),
                                      priorities=prios)
    weights = exact._count_weights(problem)
    assert weights is not None
    n_max = min(n_robots, len(tasks))
    levels = [sum(1 for p in prios if p == lv) for lv in problem.levels]

    def draw() -> tuple[tuple[int, ...], int]:
        counts = tuple(data.draw(st.integers(0, n)) for n in levels)
        return counts, data.draw(st.integers(0, n_max))

    a, b = draw(), draw()
    fa = sum(w * c for w, c in zip(weights, a[0], strict=True)) + a[1]
    fb = sum(w * c for w, c in zip(weights, b[0], strict=True)) + b[1]
    assert (fa > fb) == (a > b) and (fa == fb) == (a == b)


def test_pure_sr_instances_take_the_assignment_fast_path() -> None:
    rng = np.random.default_rng(0)
    problem = AllocationProblem.build([f"R{i}" for i in range(40)], [f"T{j}" for j in range(30)],
                                      rng.uniform(0.06, 0.95, (40, 30)).round(6))
    got = exact.solve(problem)
    assert got.optimal and "every task allocated" in got.status
    assert got.tasks_allocated == 30
