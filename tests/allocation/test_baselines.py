"""The baselines: same interface, hard rules always, deterministic for a seed, never better
than the exact optimum."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from bnmrta.allocation import SOLVERS, AllocationProblem, cbba, exact, ga

from .conftest import random_problems, run_solver

BASELINES = ["ga", "greedy", "auction"]


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(random_problems())
def test_baselines_respect_rules_i_to_iii(problem: AllocationProblem) -> None:
    best = exact.solve(problem)
    names = BASELINES + (["cbba"] if problem.is_single_robot else [])
    for name in names:
        got = run_solver(name, problem)
        problem.check(got.teams)
        assert got.key <= best.key
        assert not got.optimal
        assert run_solver(name, problem).teams == got.teams


def test_cbba_rejects_mr_tasks() -> None:
    p = AllocationProblem.build(["R1", "R2"], ["T1", "T2"], np.full((2, 2), 0.5), teams=[1, 2])
    with pytest.raises(ValueError, match="CBBA handles SR tasks only; T2"):
        cbba.solve(p)


def test_cbba_finds_the_optimum_when_bids_do_not_conflict() -> None:
    p = AllocationProblem.build(["R1", "R2", "R3"], ["T1", "T2"],
                                [[0.9, 0.1], [0.2, 0.8], [0.3, 0.3]])
    assert cbba.solve(p).assignments == {"T1": ("R1",), "T2": ("R2",)}


def test_cbba_serves_higher_priority_first() -> None:
    p = AllocationProblem.build(["R1"], ["T1", "T2"], [[0.9, 0.2]], priorities=[1, 0])
    assert cbba.solve(p).assignments == {"T2": ("R1",)}


def test_auction_announces_by_priority_then_task_order() -> None:
    p = AllocationProblem.build(["R1", "R2"], ["T1", "T2"], [[0.9, 0.8], [0.1, 0.7]],
                                priorities=[1, 0])
    # T2 (high) is auctioned first and R1 outbids R2 for it.
    assert SOLVERS["auction"](p).assignments == {"T1": ("R2",), "T2": ("R1",)}


def test_ga_is_seeded_and_time_limited() -> None:
    rng = np.random.default_rng(2)
    p = AllocationProblem.build([f"R{i}" for i in range(30)], [f"T{j}" for j in range(30)],
                                rng.uniform(0, 1, (30, 30)).round(6),
                                [int(k) for k in rng.choice([1, 2], 30)])
    a = ga.solve(p, seed=4, generations=20)
    b = ga.solve(p, seed=4, generations=20)
    assert a.teams == b.teams
    assert "20 generations" in a.status
    timed = ga.solve(p, seed=4, time_limit=0.05)
    assert timed.seconds < 1.0
    p.check(timed.teams)


def test_greedy_can_be_beaten_by_exact_on_mr_conflicts() -> None:
    # Greedy gives the best-looking MR team first and blocks two SR tasks.
    p = AllocationProblem.build(["R1", "R2"], ["T1", "T2", "T3"],
                                [[0.9, 0.5, 0.01], [0.9, 0.01, 0.5]], teams=[2, 1, 1])
    assert SOLVERS["greedy"](p).assignments == {"T1": ("R1", "R2")}
    assert exact.solve(p).assignments == {"T2": ("R1",), "T3": ("R2",)}
