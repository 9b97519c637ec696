"""`Monitor`: a mission is over only when every task is completed or can never be released
because a condition failed; a task that was simply never released never counts as done."""

from __future__ import annotations

from bnmrta.core.domain import Mission, Robot, Task
from bnmrta.mission.monitor import Monitor
from bnmrta.mission.simulate import run_mission
from bnmrta.runtime.sim import SimRuntime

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
