"""Failures and unknown obstacles in whole missions (Secs. 8.6, 9.4, 9.5 in miniature)."""

from __future__ import annotations

import warnings
from collections import Counter
from pathlib import Path

import pytest

from bnmrta.core.domain import Box, Fault, Mission
from bnmrta.io.mission_file import load_mission
from bnmrta.mission import run_mission

from .conftest import MISSIONS, mission
from .test_robustness import assert_invariants


def abnormal() -> Mission:
    """Chapter 8's distributed mission with Robot 6 failing on its way to Task 3 (Sec. 8.6);
    Tasks 5 and 6 come once Tasks 1 and 2 are done, as Table 8.15 shows."""
    m = mission("ch8_distributed")
    tasks = tuple(t.model_copy(update={"release": ("completed:T1", "completed:T2")})
                  if t.id in ("T5", "T6") else t for t in m.tasks)
    return m.model_copy(update={"tasks": tasks, "faults": (
        Fault(at=4.5, kind="robot_failure", robot="R6"),)})


def test_robot_6_fails_and_robot_4_takes_over_task_3() -> None:
    r = run_mission(abnormal())
    assert_invariants(r)
    assert r.allocation_sequence() == [
        {"T1": ("R3",), "T3": ("R6",)},
        {"T2": ("R1",), "T4": ("R4", "R5")},
        {"T3": ("R4",)},                                   # Table 8.14 (Rule VI over Task 4)
        {"T5": ("R1", "R2"), "T6": ("R5",)},               # Table 8.15
        {"T4": ("R4", "R5")},                              # Table 8.16
    ]
    failure = next(p for p in r.processes if "robot failure" in p.reasons)
    assert failure.t == pytest.approx(4.5 + 0.05, abs=0.3)
    # the failed robot still bids, with Table 6.9's driving condition
    assert max(failure.rates[failure.robots.index("R6")]) < 0.05
    p815 = next(p for p in r.processes if set(p.tasks) == {"T3", "T4", "T5", "T6"})
    from tests.conftest import printed_table
    tasks, rows = printed_table("8_15")
    for rid in ("R1", "R2", "R3", "R5"):           # standing where the text puts them
        for tid, want in zip(tasks, rows[rid], strict=True):
            assert p815.rate(rid, tid) == pytest.approx(want, abs=5e-7), (rid, tid)
    for tid in ("T5", "T6"):                        # Robot 6's own row, away from T3/T4
        assert p815.rate("R6", tid) == pytest.approx(rows["R6"][tasks.index(tid)], abs=5e-7)
    assert any(a["robot"] == "R6" and a["task"] == "T3" and not a["success"]
               for a in r.attempts)


def test_unknown_obstacle_is_bumped_into_mapped_and_driven_around() -> None:
    m = mission("ch8_distributed")
    wall = Box(min=(13.5, 11.0), max=(16.5, 19.5), known=False)   # across R3's way to T1
    m = m.model_copy(update={"faults": (Fault(at=1.0, kind="obstacle", obstacle=wall),)})
    r = run_mission(m)
    assert_invariants(r)
    assert any(e["kind"] == "blocked" and e["robot"] == "R3" for e in r.events)
    assert any(e["kind"] == "obstacle_found" and e["robot"] == "R3" for e in r.events)
    (t1,) = r.completed["T1"]
    assert t1 > 7.2                                   # longer than the straight drive
    pts = [(x, y) for _, rid, x, y in r.trajectory if rid == "R3"]
    assert not any(13.5 < x < 16.5 and 11.0 < y < 19.5 for x, y in pts)


def test_a_degraded_skill_below_the_threshold_triggers_re_allocation() -> None:
    m = mission("ch8_distributed")
    m = m.model_copy(update={"faults": (
        Fault(at=2.0, kind="skill_degradation", robot="R3", skill="camera", condition=0.0),)})
    r = run_mission(m)
    assert_invariants(r)
    re = next(p for p in r.processes if "success rate below threshold" in p.reasons)
    assert 2.0 < re.t < 3.0
    assert re.rate("R3", "T1") < 0.05
    assert re.assignments["T1"] != ("R3",)
    assert [e["robot"] for e in r.events if e["kind"] == "task_completed"
            and e["task"] == "T1"] == list(re.assignments["T1"])


def test_shipped_abnormal_mission_table_8_14() -> None:
    r = run_mission(mission("ch8_abnormal"))
    assert_invariants(r)
    seq = r.allocation_sequence()
    assert seq[:2] == [{"T1": ("R3",), "T3": ("R6",)}, {"T2": ("R1",), "T3": ("R4",)}]
    p = r.processes[1]
    assert "robot failure" in p.reasons and set(p.tasks) == {"T1", "T2", "T3", "T4"}
    from tests.conftest import printed_table
    tasks, rows = printed_table("8_14")
    for rid in ("R1", "R2", "R3", "R4", "R5"):
        for tid, want in zip(tasks, rows[rid], strict=True):
            assert p.rate(rid, tid) == pytest.approx(want, abs=5e-7), (rid, tid)
    assert all("R6" not in rs for q in r.processes[1:] for rs in q.assignments.values())


def test_a_crash_fault_in_the_mission_file_kills_the_robot_s_computer(tmp_path: Path) -> None:
    """`{at: 2, kind: crash, robot: R6}` does what `run_mission(crashes=[(2, "R6")])` does: the
    node dies (no more messages), its body stops where it is, its task is offered again."""
    path = tmp_path / "crash.yaml"
    path.write_text((MISSIONS / "ch8_distributed.yaml").read_text()
                    + "faults: [{at: 2, kind: crash, robot: R6}]\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_mission(path)
    assert m.faults == (Fault(at=2.0, kind="crash", robot="R6"),)
    r = run_mission(m)
    assert_invariants(r)
    assert [(e["t"], e["robot"]) for e in r.events if e["kind"] == "node_crashed"] == [
        (2.0, "R6")]
    last = max((p for p in r.trajectory if p[1] == "R6"), key=lambda p: p[0])
    assert last[0] == pytest.approx(2.0) and last[2:] != (20.0, 0.0)    # stopped on its way
    assert not any(e.get("robot") == "R6" for e in r.events if e["t"] > 2.0
                   and e["kind"] not in ("robots_silent",))
    t3 = [p.assignments["T3"] for p in r.processes if "T3" in p.new_assignments()]
    assert t3[0] == ("R6",) and "R6" not in t3[-1]
    same = run_mission(m.model_copy(update={"faults": ()}), crashes=[(2.0, "R6")])
    assert same.allocation_sequence() == r.allocation_sequence()
    assert same.completed == r.completed


def test_an_obstacle_on_a_target_leaves_no_phantom_and_no_livelock() -> None:
    """Reproduces item 3: a box appears at 2 s over Task 1's point. Robot 3 (no range sensor)
    bumped into it and marked a cell at its path's start, behind it, at (10, 10); fused into
    Robot 6's map, that phantom trapped Robot 6, and Task 1, which nobody can reach, was
    re-awarded to Robot 3 every 0.08 s (44,935 MRTA processes, more than 15 minutes)."""
    box = Box(min=(18.0, 18.0), max=(22.0, 22.0))
    m = mission("ch8_distributed").model_copy(update={"faults": (
        Fault(at=2.0, kind="obstacle", obstacle=box),)})
    early = run_mission(m, until=60.0)
    assert len(early.processes) < 20                  # before: over 700 in 60 s
    r = run_mission(m)
    assert r.violations == []
    assert r.verdict == "stalled" and r.end_time < 400.0
    assert sorted(r.completed) == ["T2", "T3", "T4"]  # T5, T6 wait on T1, which cannot be
    bumps = [b for e in r.events if e["kind"] == "obstacle_found" for b in e["boxes"]]
    assert bumps
    for (x0, y0), (x1, y1) in bumps:                  # every mark touches the real box
        assert x1 >= box.min[0] and x0 <= box.max[0] and y1 >= box.min[1] and y0 <= box.max[1]
    t1 = Counter(step["T1"] for step in r.allocation_sequence() if "T1" in step)
    assert max(t1.values()) <= 6, t1       # awarded again only when its map has news
    assert not any(e["kind"] == "task_failed" and e["robot"] == "R6" for e in r.events)


def test_a_robot_whose_camera_died_leaves_every_robot_with_a_camera() -> None:
    """Chapter 10's T7 takes every robot with a camera. R1's camera dies (degraded to 0) at
    11 s, before T7 is done: the team is R2 and R3 now, and T7 is done by them (found by the
    chaos campaign: R1 stayed in the team, its rate under the threshold, and T7 was announced
    again every few seconds until the time limit)."""
    m = mission("ch10_trained")
    m = m.model_copy(update={"faults": (*m.faults, Fault(
        at=10.95, kind="skill_degradation", robot="R1", skill="camera", condition=0.0))})
    r = run_mission(m, seed=5896)
    assert r.success and r.violations == [], r.verdict
    done = [p.assignments["T7"] for p in r.processes if "T7" in p.assignments]
    assert done and set(done[-1]) == {"R2", "R3"}
