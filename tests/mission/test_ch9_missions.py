"""Chapters 9 and 10: the search-and-rescue runs, checked against the allocations the text gives.

The mission files come from the world's author; each is found by what it contains (a robot
failure, an unknown obstacle, neither; Chapter 10's trained tables), and the test is skipped until
it exists. Between the processes the text describes, extra ones may happen (a completion that
changes nothing), so the text's allocations must appear in order, not back to back.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bnmrta.core.domain import Mission
from bnmrta.mission import MissionResult, run_mission

from .conftest import MISSIONS, mission
from .test_robustness import assert_invariants

Step = dict[str, tuple[str, ...]]


def _kind(m: Mission) -> str:
    if any(f.kind == "robot_failure" for f in m.faults):
        return "failing"
    unknown = m.map is not None and any(not b.known or b.appears_at > 0 for b in m.map.obstacles)
    if unknown or any(f.kind == "obstacle" for f in m.faults):
        return "obstacle"
    return "none"


def find(kind: str) -> Mission:
    if kind == "trained":
        path = MISSIONS / "ch10_trained.yaml"
        if not path.exists():
            pytest.skip("missions/ch10_trained.yaml is not there yet")
        return mission(path.stem)
    for path in sorted(Path(MISSIONS).glob("ch9_*.yaml")):
        m = mission(path.stem)
        if _kind(m) == kind:
            return m
    pytest.skip(f"no Chapter 9 mission with {kind!r} accident yet")


def assert_steps_in_order(r: MissionResult, expected: list[Step]) -> None:
    """Each expected step is part of the held allocation right after some process, in order."""
    held_after = [p.assignments for p in r.processes]
    i = 0
    for step in expected:
        while i < len(held_after) and not all(
                tuple(held_after[i].get(t, ())) == rs for t, rs in step.items()):
            i += 1
        assert i < len(held_after), (step, [p.assignments for p in r.processes])
        i += 1


NO_ACCIDENT: list[Step] = [
    {"T1": ("R1",), "T3": ("R2",), "T5": ("R3",)},             # Table 9.3 (Task 7 waits)
    {"T6": ("R6",)},                                            # Table 9.4
    {"T2": ("R4",), "T7": ("R1", "R2", "R3")},                  # Table 9.5
]


@pytest.mark.parametrize("kind", ["none", "trained"])
def test_search_and_rescue_without_accidents(kind: str) -> None:
    r = run_mission(find(kind))
    assert_invariants_released(r)
    assert_steps_in_order(r, NO_ACCIDENT)
    assert "T7" not in r.processes[0].assignments
    assert "T4" not in r.released                   # no target at Task 3's point


def test_search_and_rescue_with_one_failing_robot() -> None:
    r = run_mission(find("failing"))
    assert_invariants_released(r)
    assert_steps_in_order(r, [
        {"T1": ("R1",), "T3": ("R2",), "T5": ("R3",)},
        {"T3": ("R1",)},                                        # Table 9.6
        {"T1": ("R1",), "T6": ("R6",)},                         # Table 9.7
        {"T2": ("R4",), "T7": ("R1", "R3")},                    # Table 9.8
    ])


def test_search_and_rescue_with_one_unknown_obstacle() -> None:
    r = run_mission(find("obstacle"))
    assert_invariants_released(r)
    assert_steps_in_order(r, [
        {"T1": ("R1",), "T3": ("R2",), "T5": ("R3",)},
        {"T3": ("R3",), "T6": ("R6",)},                         # Table 9.9
        {"T3": ("R1",), "T2": ("R4",)},                         # Table 9.10
        {"T7": ("R1", "R2", "R3"), "T2": ("R4",), "T6": ("R6",)},   # Table 9.11
    ])
    assert any(e["kind"] == "obstacle_found" for e in r.events)


def assert_invariants_released(r: MissionResult) -> None:
    """Every released task completed exactly once (Task 4 is never released: no target)."""
    assert r.violations == [] and r.success, r.verdict
    assert set(r.completed) == set(r.released)
    assert all(len(ts) == 1 for ts in r.completed.values())


__all__ = ["assert_invariants"]


@pytest.mark.parametrize("kind,table", [("none", "9_3"), ("trained", "10_11")])
def test_first_process_prints_table_9_3_and_10_11(kind: str, table: str) -> None:
    from tests.conftest import printed_table

    r = run_mission(find(kind), until=1.0)
    p = r.processes[0]
    tasks, rows = printed_table(table)
    assert set(p.tasks) == set(tasks)
    for rid, row in rows.items():
        for tid, want in zip(tasks, row, strict=True):
            assert p.rate(rid, tid) == pytest.approx(want, abs=6e-7), (rid, tid)


def test_the_obstacle_run_re_allocates_on_the_cost_change() -> None:
    r = run_mission(find("obstacle"))
    cost = [p for p in r.processes if "obstacle found (cost change)" in p.reasons]
    assert cost and cost[0].t < min(t for ts in r.completed.values() for t in ts)
