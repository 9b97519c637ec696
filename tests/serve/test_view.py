"""The viewer's state fold: statuses, holders, obstacles, requests, revisions, and agreement
with what a whole simulated run reports."""

from __future__ import annotations

import warnings
from typing import Any

import pytest

from bnmrta.core.domain import Mission
from bnmrta.io.mission_file import load_mission, mission_from_document
from bnmrta.mission.simulate import run_mission
from bnmrta.serve.hub import Frame, ViewHub
from bnmrta.serve.view import MissionView
from tests.conftest import MISSIONS


def small() -> Mission:
    return mission_from_document({
        "robots": [{"id": "R1", "skills": ["driving", "camera"], "battery": 3.0,
                    "position": [0, 0]},
                   {"id": "R2", "skills": ["driving", "camera"], "battery": 3.2,
                    "position": [5, 0]}],
        "tasks": [{"id": "T1", "skills": ["driving", "camera"], "target": [4, 4],
                   "priority": "high"},
                  {"id": "T2", "skills": ["driving"], "target": [8, 0],
                   "release": "completed:T1"}],
        "map": {"bounds": [[-10, -10], [20, 20]],
                "obstacles": [{"min": [1, 1], "max": [2, 2]},
                              {"min": [6, 6], "max": [7, 7], "known": False}]}}, "small")


def by_id(items: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {x["id"]: x for x in items}


def alloc(t: float, pid: str, assignments: dict[str, list[str]], tasks: list[str],
          **extra: Any) -> dict[str, Any]:
    return {"kind": "allocation", "t": t, "robot": "R1", "process": pid, "tasks": tasks,
            "robots": ["R1", "R2"], "rates": [[0.5] * len(tasks)] * 2,
            "assignments": assignments, "reasons": ["task release"], "missing": [], "kept": {},
            **extra}


def test_a_task_goes_pending_released_allocated_in_progress_completed() -> None:
    v = MissionView(small())
    seen = [by_id(v.part("tasks"))["T1"]["status"]]
    for ev in [{"kind": "task_released", "t": 0.0, "task": "T1"},
               alloc(0.1, "1:R1", {"T1": ["R2"]}, ["T1"]),
               {"kind": "task_started", "t": 0.2, "robot": "R2", "task": "T1"},
               {"kind": "robot_done", "t": 3.0, "robot": "R2", "task": "T1", "found": True},
               {"kind": "task_completed", "t": 3.0, "robot": "R2", "task": "T1",
                "found": True}]:
        v.apply(ev)
        seen.append(by_id(v.part("tasks"))["T1"]["status"])
    # done but not yet declared complete by the task list: still allocated for a moment
    assert seen == ["pending", "released", "allocated", "in progress", "allocated",
                    "completed"]
    t1 = by_id(v.part("tasks"))["T1"]
    assert t1["completed_at"] == 3.0 and t1["found"] is True and t1["priority"] == "high"
    r2 = by_id(v.part("robots"))["R2"]
    assert r2["status"] == "idle" and r2["task"] is None


def test_initial_statuses_and_a_start_task_pending_until_released() -> None:
    v = MissionView(small())
    tasks = by_id(v.part("tasks"))
    assert tasks["T1"]["status"] == "pending" and tasks["T2"]["status"] == "pending"
    v.apply({"kind": "task_released", "t": 0.0, "task": "T1"})
    assert by_id(v.part("tasks"))["T1"]["status"] == "released"


def test_a_new_allocation_moves_holders_and_frees_the_old_holder() -> None:
    v = MissionView(small())
    v.apply({"kind": "task_released", "t": 0.0, "task": "T1"})
    v.apply(alloc(0.1, "1:R1", {"T1": ["R1"]}, ["T1"]))
    assert by_id(v.part("robots"))["R1"]["task"] == "T1"
    v.apply(alloc(5.0, "2:R1", {"T1": ["R2"]}, ["T1"]))
    robots, t1 = by_id(v.part("robots")), by_id(v.part("tasks"))["T1"]
    assert t1["holders"] == ["R2"] and robots["R2"]["task"] == "T1"
    assert robots["R1"]["task"] is None
    v.apply(alloc(6.0, "3:R1", {}, ["T1"]))      # offered, given to nobody
    assert by_id(v.part("tasks"))["T1"]["holders"] == []
    assert by_id(v.part("tasks"))["T1"]["status"] == "released"
    procs = v.part("processes")
    assert [p["process"] for p in procs] == ["1:R1", "2:R1", "3:R1"]
    assert procs[1]["assignments"] == {"T1": ["R2"]} and procs[1]["rates"] == [[0.5], [0.5]]


def test_announcement_is_the_current_process_until_its_allocation() -> None:
    v = MissionView(small())
    v.apply({"kind": "announcement", "t": 1.0, "robot": "R1", "process": "4:R1",
             "tasks": ["T1"], "reasons": ["task release"]})
    assert v.snapshot()["current"] == {"process": "4:R1", "t": 1.0, "auctioneer": "R1",
                                       "tasks": ["T1"], "reasons": ["task release"]}
    v.apply(alloc(1.1, "4:R1", {"T1": ["R1"]}, ["T1"]))
    assert v.snapshot()["current"] is None


def test_failures_crashes_and_rejoins() -> None:
    v = MissionView(small())
    v.apply({"kind": "task_started", "t": 1.0, "robot": "R1", "task": "T1"})
    v.apply({"kind": "node_crashed", "t": 2.0, "robot": "R1"})
    assert by_id(v.part("robots"))["R1"]["status"] == "crashed"
    assert by_id(v.part("tasks"))["T1"]["working"] == []
    v.apply({"kind": "node_rejoined", "t": 3.0, "robot": "R1"})
    assert by_id(v.part("robots"))["R1"]["status"] == "idle"
    v.apply({"kind": "robot_failure", "t": 4.0, "robot": "R2", "reason": "fault"})
    assert by_id(v.part("robots"))["R2"]["status"] == "failed"


def test_obstacles_known_unknown_appeared_and_sensed() -> None:
    v = MissionView(small())
    obs = by_id(v.part("obstacles"))
    assert obs["w0"]["known"] and obs["w0"]["active"] and obs["w0"]["source"] == "map"
    assert not obs["w1"]["known"] and obs["w1"]["active"]
    v.apply({"kind": "obstacle_appeared", "t": 2.0, "robot": None, "obstacle": 2,
             "source": "fault", "box": [[10, 10], [12, 11]], "on_robots": []})
    v.apply({"kind": "obstacle_sensed", "t": 3.0, "robot": "R2", "obstacle": 1,
             "part": [[6, 6], [6.5, 7]]})
    obs = by_id(v.part("obstacles"))
    assert obs["w2"]["box"] == [[10.0, 10.0], [12.0, 11.0]] and obs["w2"]["source"] == "fault"
    assert obs["s1:R2"]["box"] == [[6.0, 6.0], [6.5, 7.0]] and obs["s1:R2"]["by"] == ["R2"]
    assert obs["w1"]["by"] == ["R2"]


def test_requests_as_the_robots_took_them_in() -> None:
    v = MissionView(small())
    spec = {"id": "T9", "skills": ["driving"], "target": [3.0, 3.0], "priority": "low",
            "robots": {"count": 1, "all_with": None}, "deliver_to": None}
    for rid in ("R1", "R2"):          # every robot reports it: folded once
        v.apply({"kind": "task_added", "t": 1.0, "robot": rid, "task": "T9", "spec": spec})
    assert [t["id"] for t in v.part("tasks")] == ["T1", "T2", "T9"]
    t9 = by_id(v.part("tasks"))["T9"]
    assert (t9["status"], t9["priority"], t9["target"], t9["robots"]) == \
        ("pending", "low", [3.0, 3.0], "1")
    v.apply({"kind": "task_released", "t": 1.0, "task": "T9"})
    v.apply(alloc(1.1, "2:R1", {"T9": ["R1"]}, ["T9"]))
    v.apply({"kind": "priority_changed", "t": 2.0, "robot": "R1", "task": "T9",
             "priority": "high"})
    v.apply({"kind": "task_cancelled", "t": 3.0, "robot": "R1", "task": "T9"})
    t9 = by_id(v.part("tasks"))["T9"]
    assert (t9["status"], t9["priority"], t9["holders"]) == ("cancelled", "high", [])
    assert by_id(v.part("robots"))["R1"]["task"] is None
    v.apply({"kind": "robot_out_of_service", "t": 4.0, "robot": "R2", "of": "R1"})
    assert by_id(v.part("robots"))["R1"]["status"] == "out of service"
    v.apply({"kind": "robot_returned", "t": 5.0, "robot": "R2", "of": "R1"})
    assert by_id(v.part("robots"))["R1"]["status"] == "idle"


def test_poses_trails_and_battery_from_the_distance_driven() -> None:
    v = MissionView(small())
    v.move(1.0, "R1", 3.0, 4.0)              # 5 inches at 0.0005 V per inch
    v.move(1.1, "R1", 3.1, 4.0)              # closer than TRAIL_STEP: no new trail point
    r1 = v.snapshot()["robots"][0]
    assert r1["trail"] == [[0.0, 0.0], [3.0, 4.0]]
    assert r1["battery"] == pytest.approx(3.0 - 0.0005 * 5.1)
    v.move(2.0, "R1", 3.1, 4.0, battery=2.5, alive=False)   # a true sample says
    r1 = v.snapshot()["robots"][0]
    assert (r1["battery"], r1["status"]) == (2.5, "failed")
    v.move(2.0, "R9", 0.0, 0.0)              # not a robot of the mission: ignored
    assert [r["id"] for r in v.part("robots")] == ["R1", "R2"]


def test_delta_carries_only_what_changed_after_a_revision() -> None:
    v = MissionView(small())
    snap = v.snapshot()
    assert {r["id"] for r in snap["robots"]} == {"R1", "R2"}
    assert {t["id"] for t in snap["tasks"]} == {"T1", "T2"} and len(snap["obstacles"]) == 2
    rev = snap["rev"]
    assert v.delta(rev)["robots"] == [] and v.delta(rev)["events"] == []
    v.move(1.0, "R2", 6.0, 0.0)
    v.apply({"kind": "task_released", "t": 1.0, "task": "T1"})
    d = v.delta(rev)
    assert [r["id"] for r in d["robots"]] == ["R2"] and [t["id"] for t in d["tasks"]] == ["T1"]
    assert [e["kind"] for e in d["events"]] == ["task_released"] and d["rev"] == v.rev
    assert v.delta(d["rev"])["robots"] == [] and v.delta(d["rev"])["tasks"] == []


def test_hub_frames_and_their_json_form() -> None:
    hub = ViewHub.of(small())
    frame = Frame(t=2.0, events=[{"kind": "task_released", "t": 1.5, "task": "T1"}],
                  poses=[("R1", 1.0, 1.0, 2.9, True)])
    hub.push(Frame.from_json(frame.to_json()))
    snap = hub.snapshot()
    assert snap["t"] == 2.0 and by_id(snap["robots"])["R1"]["battery"] == 2.9
    assert by_id(snap["tasks"])["T1"]["status"] == "released"
    hub.push(Frame(t=3.0, verdict="all tasks completed"))
    assert hub.snapshot()["over"] and hub.snapshot()["verdict"] == "all tasks completed"


@pytest.mark.parametrize("name", ["ch8_distributed.yaml", "ch9_unknown_obstacle.yaml"])
def test_folding_a_whole_run_agrees_with_its_result(name: str) -> None:
    """Every event and pose of a simulated run, folded: the tasks completed are the result's,
    each robot stands where the world's trajectory last put it, every process is there."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_mission(MISSIONS / name)
        result = run_mission(m)
    v = MissionView(m)
    for e in result.events:
        v.apply(e)
    for t, rid, x, y in result.trajectory:
        v.move(t, rid, x, y)
    tasks = by_id(v.part("tasks"))
    assert {t for t, x in tasks.items() if x["status"] == "completed"} == set(result.completed)
    last = {rid: (x, y) for _, rid, x, y in result.trajectory}
    assert {r["id"]: (r["x"], r["y"]) for r in v.part("robots")} == last
    assert [p["process"] for p in v.part("processes")] == [p.process for p in result.processes]
    assert v.event_count == len(result.events)
