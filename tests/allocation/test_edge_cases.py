"""Degenerate instances: every solver returns a valid allocation and exact proves it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bnmrta.allocation import AllocationProblem, auction, brute, exact, greedy

from .conftest import run_solver

SOLVER_NAMES = ["exact", "ga", "greedy", "auction"]


@pytest.mark.parametrize("solver", SOLVER_NAMES)
def test_no_robot_above_the_threshold(solver: str) -> None:
    p = AllocationProblem.build(["R1", "R2"], ["T1", "T2"], np.full((2, 2), 0.05))
    got = run_solver(solver, p, seed=0)
    assert got.assignments == {}
    assert got.unallocated_tasks == ("T1", "T2")
    assert got.unassigned_robots == ("R1", "R2")
    assert got.objective == 0.0


def test_more_tasks_than_robots_keeps_the_best_by_priority() -> None:
    rates = [[0.9, 0.2, 0.8], [0.3, 0.9, 0.8]]
    p = AllocationProblem.build(["R1", "R2"], ["T1", "T2", "T3"], rates, priorities=[1, 1, 0])
    got = exact.solve(p)
    # T3 (high) first; then the best of T1/T2 with the remaining robot.
    assert got.assignments == {"T1": ("R1",), "T3": ("R2",)}
    assert got.tasks_by_priority == {0: 1, 1: 1}


def test_mr_task_that_cannot_be_staffed() -> None:
    p = AllocationProblem.build(["R1", "R2", "R3"], ["T1", "T2"],
                                [[0.9, 0.5], [0.01, 0.6], [0.02, 0.7]], teams=[2, 1])
    assert p.staffable == (False, True)
    for name in SOLVER_NAMES:
        got = run_solver(name, p, seed=0)
        assert "T1" in got.unallocated_tasks
    assert exact.solve(p).assignments == {"T2": ("R3",)}


def test_mr_task_all_or_nothing_beats_half_staffing() -> None:
    # Rule II: an MR task never runs short-handed, even if that leaves a robot idle.
    p = AllocationProblem.build(["R1", "R2", "R3"], ["T1", "T2"],
                                [[0.9, 0.01], [0.9, 0.01], [0.01, 0.9]], teams=[3, 1])
    got = exact.solve(p)
    assert got.assignments == {"T2": ("R3",)}


def test_rule_v_prefers_more_robots_over_eq_6_8() -> None:
    # Two SR tasks with one robot each, or one MR task with both: same number of tasks, so
    # Rule V (more robots) decides before Eq. 6.8.
    p = AllocationProblem.build(["R1", "R2"], ["T1", "T2"], [[0.9, 0.2], [0.01, 0.2]],
                                teams=[1, 2])
    got = exact.solve(p)
    assert got.assignments == {"T2": ("R1", "R2")}
    assert got.robots_assigned == 2


def test_all_skill_task_with_no_working_robot() -> None:
    p = AllocationProblem.build(["R1"], ["T1", "T2"], [[0.9, 0.9]], teams=[[], 1])
    assert p.staffable == (False, True)
    assert exact.solve(p).assignments == {"T2": ("R1",)}


def test_no_tasks_and_no_robots() -> None:
    p = AllocationProblem.build(["R1"], [], np.zeros((1, 0)))
    assert exact.solve(p).assignments == {}
    q = AllocationProblem.build([], ["T1"], np.zeros((0, 1)))
    got = exact.solve(q)
    assert got.unallocated_tasks == ("T1",)
    assert brute.solve(q).key == got.key


def test_json_document_matches_the_cli_contract() -> None:
    p = AllocationProblem.build(["R1", "R2", "R3"], ["T1", "T3"],
                                [[0.3, 0.1], [0.6, 0.2], [0.2, 0.7]])
    doc = exact.solve(p).to_json_dict()
    assert doc["assignments"] == {"T1": ["R2"], "T3": ["R3"]}
    assert doc["unassigned_robots"] == ["R1"]
    assert doc["unallocated_tasks"] == []
    assert doc["objective"] == pytest.approx(1.3)
    assert doc["optimal"] is True
    assert doc["solver"] == "exact"
    assert doc["seconds"] >= 0
    json.dumps(doc)


def test_time_limit_reports_not_proven() -> None:
    rng = np.random.default_rng(5)
    n = 60
    rates = rng.uniform(0.06, 0.95, (n, n)).round(6)
    teams = [int(k) for k in rng.choice([1, 2, 3], n)]
    prios = rng.integers(0, 3, n).tolist()
    p = AllocationProblem.build([f"R{i}" for i in range(n)], [f"T{j}" for j in range(n)], rates,
                                teams, prios)
    got = exact.solve(p, time_limit=1e-4)
    assert not got.optimal
    assert "time limit" in got.status
    p.check(got.teams)
    assert got.key >= greedy.solve(p).key  # never less than the cheap baselines
    assert got.key >= auction.solve(p).key
