"""The mission's monitor: a mission is over only when every task is completed, cancelled, or
can never be released because a condition failed (a task that was simply never released, such
as one in a release cycle, never counts as done); with tasks changed at run time it waits for
the additions a mission file schedules, learns the others from the agents' events, and counts
cancelled tasks (and what waits on them) as resolved."""

from __future__ import annotations

from typing import Any

import pytest

from bnmrta.core.domain import CancelTask, Mission, Robot, Task
from bnmrta.mission.monitor import Monitor
from bnmrta.mission.simulate import run_mission
from bnmrta.runtime.sim import SimRuntime
from tests.mission.conftest import mission
from tests.mission.test_requests import team

T1 = {"id": "T1", "skills": ["driving"], "target": [5, 5]}
T9 = {"id": "T9", "skills": ["driving"], "target": [-5, 5]}


def kinds(events: list[dict[str, Any]], kind: str) -> list[tuple[float, str]]:
    return [(e["t"], e["task"]) for e in events if e["kind"] == kind]


def test_a_scheduled_addition_keeps_the_mission_open_until_it_is_done() -> None:
    m = team("distributed", [T1], [{"at": 10, "op": "add_task", "task": T9}])
    rt = SimRuntime()
    mon = Monitor(m, rt, None)
    mon.emit("task_completed", {"t": 4.0, "robot": "R1", "task": "T1"})
    assert not mon.done and "T9" not in mon.released       # expected, not heard of yet
    rt.run(until=10.0)
    mon.emit("task_added", {"t": 10.0, "robot": "R2", "task": "T9", "spec": T9})
    mon.emit("task_added", {"t": 10.0, "robot": "R3", "task": "T9", "spec": T9})
    assert mon.released["T9"] == 10.0 and mon.added == {"T9": 10.0} and not mon.done
    mon.emit("task_completed", {"t": 15.0, "robot": "R2", "task": "T9"})
    assert mon.done
    assert kinds(mon.events, "task_released") == [(0.0, "T1"), (10.0, "T9")]


def test_a_task_added_live_is_learned_with_its_release_time() -> None:
    m = team("distributed", [T1], [])
    rt = SimRuntime()
    mon = Monitor(m, rt, None)
    mon.emit("task_completed", {"t": 2.0, "robot": "R1", "task": "T1"})
    assert mon.done                                        # nothing else known: over
    rt.run(until=3.0)
    later = {**T9, "release": "t=8"}
    mon.emit("task_added", {"t": 3.0, "robot": "R4", "task": "T9", "spec": later})
    assert not mon.done and "T9" not in mon.released and mon.tasks["T9"].target == (-5, 5)
    rt.run(until=20.0)
    assert mon.released["T9"] == 8.0 and not mon.done
    mon.emit("task_cancelled", {"t": 9.0, "robot": "R4", "task": "T9"})
    assert mon.done and mon.cancelled == {"T9": 9.0}


def test_tasks_waiting_on_a_cancelled_task_are_not_required() -> None:
    after = {"id": "T2", "skills": ["driving"], "target": [1, 1], "release": "completed:T1"}
    seen = {"id": "T3", "skills": ["driving"], "target": [2, 1], "release": "released:T1"}
    m = team("distributed", [T1, after, seen], [])
    mon = Monitor(m, SimRuntime(), None)
    assert not mon.done and set(mon.released) == {"T1", "T3"}
    mon.emit("task_cancelled", {"t": 1.0, "robot": "R1", "task": "T1"})
    assert not mon.releasable("T2") and mon.releasable("T3")   # T3 was released with T1
    assert not mon.done
    mon.emit("task_completed", {"t": 6.0, "robot": "R1", "task": "T3"})
    assert mon.done and "T2" not in mon.released


R1 = Robot(id="R1", skills=("driving",), battery=3.3, position=(0, 0))


def task(tid: str, release: str | list[str] = "start") -> Task:
    return Task(id=tid, skills=("driving",), target=(3, 4), release=release)


def built_in_code(*tasks: Task) -> Mission:
    """A mission whose tasks were swapped after validation (`model_copy` does not validate):
    what a program can hand the monitor without going through the loader."""
    return Mission(robots=[R1], tasks=[task("T0")]).model_copy(update={"tasks": tasks})


def completed(m: Monitor, tid: str, found: bool | None = True) -> None:
    m.emit("task_completed", {"t": 1.0, "task": tid, "found": found})


def test_a_release_cycle_is_never_resolved() -> None:
    mission = built_in_code(task("T0"), task("T1", "completed:T2"), task("T2", "completed:T1"),
                            task("T3", "found:T1"), task("T4", "released:T3"),
                            task("T5", "completed:T5"))
    m = Monitor(mission, SimRuntime(), None)
    completed(m, "T0")
    assert set(m.released) == {"T0"}
    assert [m.releasable(t) for t in ("T1", "T2", "T3", "T4", "T5")] == [True] * 5
    assert not m.done


def test_a_failed_condition_resolves_what_waits_on_it() -> None:
    # T0 is completed without finding its target: T1 (found:T0) and T2 (completed:T1) can never
    # be released, so the mission is over; T3 (completed:T0) is released and still open
    mission = built_in_code(task("T0"), task("T1", "found:T0"), task("T2", "completed:T1"),
                            task("T3", "completed:T0"))
    m = Monitor(mission, SimRuntime(), None)
    completed(m, "T0", found=False)
    assert [m.releasable(t) for t in ("T1", "T2", "T3")] == [False, False, True]
    assert set(m.released) == {"T0", "T3"} and not m.done
    completed(m, "T3")
    assert m.done


def test_a_cyclic_mission_built_in_code_does_not_succeed() -> None:
    # before the fix: "all tasks completed", success, with T1 and T2 never released
    mission = built_in_code(task("T0"), task("T1", "completed:T2"), task("T2", "completed:T1"))
    result = run_mission(mission, seed=0, stall_limit=30.0)
    assert result.completed.keys() == {"T0"} and set(result.released) == {"T0"}
    assert not result.success and result.verdict == "stalled"


def test_a_run_ends_once_only_never_staffable_tasks_are_left() -> None:
    """T2 needs an arm nobody has (the loader warns), T3 waits on T2: once T1 is done nothing
    more can happen, and the run says so then instead of waiting out the stall limit (300 s
    of mission time; live, as many seconds of the operator's)."""
    m = Mission.model_validate({
        "cpts": "expert",
        "robots": [{"id": "R1", "skills": ["driving", "camera"], "battery": 4.5,
                    "position": [0, 0]}],
        "tasks": [{"id": "T1", "skills": ["driving", "camera"], "target": [6, 0]},
                  {"id": "T2", "skills": ["driving", "arm"], "target": [3, 3]},
                  {"id": "T3", "skills": ["driving"], "target": [1, 5],
                   "release": "completed:T2"}],
        "world": {"time_limit": 600}})
    r = run_mission(m)
    assert list(r.completed) == ["T1"] and not r.success
    assert r.verdict == "stalled: T2 can never be staffed"
    assert r.end_time == pytest.approx(r.completed["T1"][0])
    # a cancellation still to come keeps the run going until it arrives
    later = m.model_copy(update={"requests": (CancelTask(at=50.0, task="T2"),)})
    r = run_mission(later)
    assert set(r.cancelled) == {"T2"} and r.success and r.end_time >= 50.0


def test_execution_is_checked_in_the_order_of_the_events_times_not_their_arrival() -> None:
    """R1 gives T1 up at 4.00 s and R2 starts it at 4.01 s; over a live team's links R2's
    event may arrive first. Two robots on a one-robot task only when it really happened."""
    from bnmrta.mission.monitor import check_invariants

    m = mission("ch8_distributed")
    start = {"kind": "task_started", "robot": "R1", "task": "T1", "t": 1.0}
    gave_up = {"kind": "task_abandoned", "robot": "R1", "task": "T1", "t": 4.0}
    taken = {"kind": "task_started", "robot": "R2", "task": "T1", "t": 4.01}
    assert check_invariants(m, [], {}, [start, taken, gave_up]) == []
    late = {**gave_up, "t": 4.02}
    assert check_invariants(m, [], {}, [start, taken, late]) == [
        "t=4.01: 2 robots execute T1, its team is 1"]
