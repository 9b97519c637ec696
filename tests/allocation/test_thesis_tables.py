"""Every printed rate table of Chapters 8-10 gives the allocation the text describes.

Texts: Sec. 8.3-8.6 (Tables 8.5-8.16), Sec. 9.3-9.5 (Tables 9.3-9.11), Sec. 10.3 (10.11-10.13).
Where the text is silent about a table (8.15, 8.16), the expectation follows from it: Robot 4
keeps Task 3, Task 6 is done before Task 4 (the changed "order of task execution") and Tasks 3
and 6 complete before Table 8.16, where Robots 1 and 2 keep Task 5.
"""

from __future__ import annotations

import pytest

from bnmrta.allocation import brute, exact

from .conftest import run_solver, thesis_problem

EXPECTED: dict[str, dict[str, tuple[str, ...]]] = {
    # Sec. 8.3, centralized
    "8_5": {"T1": ("R3",), "T3": ("R6",)},
    "8_6": {"T1": ("R3",), "T2": ("R2",), "T3": ("R6",), "T4": ("R4", "R5")},
    "8_7": {"T5": ("R2", "R6"), "T6": ("R3",)},
    # Sec. 8.4, decentralized: "similar to the result in the centralized MRS"
    "8_8": {"T1": ("R3",), "T3": ("R6",)},
    "8_9": {"T1": ("R3",), "T2": ("R2",), "T3": ("R6",), "T4": ("R4", "R5")},
    "8_10": {"T5": ("R2", "R6"), "T6": ("R3",)},
    # Sec. 8.5, distributed; 8.13: Robots 1 and 6 tie for Task 5, the text picks Robot 1
    "8_11": {"T1": ("R3",), "T3": ("R6",)},
    "8_12": {"T1": ("R3",), "T2": ("R1",), "T3": ("R6",), "T4": ("R4", "R5")},
    "8_13": {"T5": ("R1", "R2"), "T6": ("R3",)},
    # Sec. 8.6, Robot 6 failed: Robot 4 takes over Task 3 (Robots 4 and 5 tie)
    "8_14": {"T1": ("R3",), "T2": ("R1",), "T3": ("R4",)},
    "8_15": {"T3": ("R4",), "T5": ("R1", "R2"), "T6": ("R5",)},
    "8_16": {"T4": ("R4", "R5"), "T5": ("R1", "R2")},
    # Sec. 9.3, no accidents
    "9_3": {"T1": ("R1",), "T3": ("R2",), "T5": ("R3",)},
    "9_4": {"T1": ("R1",), "T3": ("R2",), "T6": ("R6",)},
    "9_5": {"T2": ("R4",), "T6": ("R6",), "T7": ("R1", "R2", "R3")},
    # Sec. 9.4, Robot 2 failed
    "9_6": {"T3": ("R1",), "T5": ("R3",)},
    "9_7": {"T1": ("R1",), "T6": ("R6",)},
    "9_8": {"T2": ("R4",), "T6": ("R6",), "T7": ("R1", "R3")},
    # Sec. 9.5, unknown obstacle: Robot 3 takes over Task 3, then Robot 1
    "9_9": {"T1": ("R1",), "T3": ("R3",), "T6": ("R6",)},
    "9_10": {"T2": ("R4",), "T3": ("R1",), "T6": ("R6",)},
    "9_11": {"T2": ("R4",), "T6": ("R6",), "T7": ("R1", "R2", "R3")},
    # Sec. 10.3, after training: the same allocations as before training
    "10_11": {"T1": ("R1",), "T3": ("R2",), "T5": ("R3",)},
    "10_12": {"T1": ("R1",), "T3": ("R2",), "T6": ("R6",)},
    "10_13": {"T2": ("R4",), "T6": ("R6",), "T7": ("R1", "R2", "R3")},
}


@pytest.mark.parametrize("table", sorted(EXPECTED))
def test_exact_gives_the_allocation_in_the_text(table: str) -> None:
    problem = thesis_problem(table)
    got = exact.solve(problem)
    assert got.assignments == EXPECTED[table]
    assert got.optimal and got.gap == 0.0
    unallocated = [t for t in problem.tasks if t not in EXPECTED[table]]
    assert list(got.unallocated_tasks) == unallocated
    assert got.key == brute.solve(problem).key


def test_table_8_13_tie_goes_to_the_lower_robot() -> None:
    problem = thesis_problem("8_13")
    r1, r6 = problem.robots.index("R1"), problem.robots.index("R6")
    t5 = problem.tasks.index("T5")
    assert problem.rates[r1, t5] == problem.rates[r6, t5] == 0.669572
    got = exact.solve(problem)
    assert got.assignments["T5"] == ("R1", "R2")
    assert got.objective == pytest.approx((0.669572 + 0.693208) / 2 + 0.669572)


def test_table_8_14_rule_vi_keeps_the_high_priority_task() -> None:
    # Without priorities Rule V prefers Robots 4 and 5 on Task 4 (four robots, not three).
    flat = exact.solve(thesis_problem("8_14", priorities=False))
    assert flat.assignments["T4"] == ("R4", "R5")
    assert "T3" in flat.unallocated_tasks
    ranked = exact.solve(thesis_problem("8_14"))
    assert ranked.assignments["T3"] == ("R4",)
    assert ranked.tasks_by_priority == {0: 2, 1: 1}
    assert ranked.robots_assigned == 3


def test_table_9_3_task_7_needs_all_camera_robots() -> None:
    got = exact.solve(thesis_problem("9_3"))
    assert got.unallocated_tasks == ("T7",)
    assert got.unassigned_robots == ("R4", "R5", "R6")


@pytest.mark.parametrize("solver", ["ga", "greedy", "auction"])
@pytest.mark.parametrize("table", ["8_6", "8_13", "8_14", "9_5", "9_8"])
def test_baselines_obey_the_hard_rules_on_the_printed_tables(table: str, solver: str) -> None:
    problem = thesis_problem(table)
    got = run_solver(solver, problem, seed=3)
    problem.check(got.teams)  # Rules I-III
    assert got.key <= exact.solve(problem).key
