"""Run-time requests (`bnmrta.mission.requests`): parsing and checking, the sender, and whole
simulated missions in the three set-ups where tasks are added, cancelled and re-prioritised and
robots go out of service and come back, on a perfect and on a lossy network."""

from __future__ import annotations

from typing import Any

import pytest

from bnmrta.core.domain import AddTask, Box, Mission, RobotOut, Task
from bnmrta.errors import InputError
from bnmrta.io.mission_file import mission_from_document
from bnmrta.mission import MissionResult, run_mission
from bnmrta.mission.requests import (
    RequestSender,
    check_request,
    parse_request,
    parse_request_text,
)
from bnmrta.runtime.base import Message, Performative
from bnmrta.runtime.sim import SimRuntime
from bnmrta.topics import OPS_ACK, OPS_REQUEST

from .conftest import mission

SETUPS = ("centralized", "decentralized", "distributed")


def team_doc(setup: str, tasks: list[dict[str, Any]], requests: list[dict[str, Any]],
             **extra: Any) -> dict[str, Any]:
    """Four robots on an open 60-inch square; only R2 has an arm. Centralized: R1 is the
    controller (MT with one task of another mission); decentralized: teams {R1, R2} and
    {R3, R4} led by R1 and R3."""
    system: Any = {"centralized": {"kind": "centralized", "controller": "R1"},
                   "decentralized": {"kind": "decentralized",
                                     "teams": {"a": ["R1", "R2"], "b": ["R3", "R4"]},
                                     "leaders": {"a": "R1", "b": "R3"}},
                   "distributed": "distributed"}[setup]
    robots = [
        {"id": "R1", "skills": ["driving"], "battery": 3.3, "position": [0, 0],
         **({"type": "MT", "other_tasks": 1} if setup == "centralized" else {})},
        {"id": "R2", "skills": ["driving", "arm"], "battery": 3.3, "position": [10, 0]},
        {"id": "R3", "skills": ["driving"], "battery": 3.3, "position": [-10, 0]},
        {"id": "R4", "skills": ["driving"], "battery": 3.3, "position": [0, -10]},
    ]
    return {"name": f"requests-{setup}", "cpts": "expert", "system": system,
            "map": {"bounds": [[-30, -30], [30, 30]]}, "robots": robots, "tasks": tasks,
            "requests": requests, **extra}


def team(setup: str, tasks: list[dict[str, Any]], requests: list[dict[str, Any]],
         **extra: Any) -> Mission:
    return mission_from_document(team_doc(setup, tasks, requests, **extra), "test")


def started(r: MissionResult, task: str) -> list[tuple[float, str]]:
    return [(float(e["t"]), str(e["robot"])) for e in r.events
            if e["kind"] == "task_started" and e["task"] == task]


def assert_clean(r: MissionResult) -> None:
    assert r.violations == []
    assert r.success, r.verdict
    assert all(len(ts) == 1 for ts in r.completed.values()), r.completed


# ------------------------------------------------------------------ parsing and checking
def test_every_request_kind_parses_with_an_id_generated_when_absent() -> None:
    docs = [{"op": "add_task", "task": {"id": "T9", "skills": ["driving"], "target": [1, 2]}},
            {"op": "cancel_task", "task": "T1"},
            {"op": "set_priority", "task": "T1", "priority": "low"},
            {"op": "robot_out", "robot": "R2"}, {"op": "robot_in", "robot": "R2"}]
    reqs = [parse_request(d, "console") for d in docs]
    assert [r.op for r in reqs] == ["add_task", "cancel_task", "set_priority", "robot_out",
                                    "robot_in"]
    assert len({r.id for r in reqs}) == 5 and all(r.at is None for r in reqs)
    add = reqs[0]
    assert isinstance(add, AddTask) and add.task.release == ("start",)   # released on receipt
    assert parse_request({**docs[1], "id": "c-1"}, "console").id == "c-1"


@pytest.mark.parametrize("doc,field,message", [
    ({"op": "add_task", "task": {"id": "T9", "skills": ["driving"], "target": [1, 2],
                                 "priority": "urgent"}},
     "task.priority", "Input should be 'high', 'medium' or 'low'"),
    ({"op": "add_task", "task": {"id": "T9", "skills": [], "target": [1, 2]}},
     "task.skills", "a task needs at least one skill"),
    ({"op": "add_task", "task": {"id": "T9", "skills": ["driving"]}}, "task.target",
     "Field required"),
    ({"op": "set_priority", "task": "T1"}, "priority", "Field required"),
    ({"op": "robot_out", "robot": "R1", "colour": "red"}, "colour",
     "Extra inputs are not permitted"),
    ({"op": "cancel"}, "op", "'cancel' is not a request"),
    ({"task": "T1"}, "op", "missing"),
    ({"op": "cancel_task", "task": "T1", "at": 5}, "at", "only a mission file's requests"),
])
def test_bad_requests_are_refused_naming_the_field(doc: dict[str, Any], field: str,
                                                   message: str) -> None:
    with pytest.raises(InputError) as e:
        parse_request(doc, "console")
    assert e.value.source == "console" and e.value.field == field
    assert message in e.value.message
    assert str(e.value).startswith(f"console: {field}: ")


def test_request_text_that_is_not_json_names_the_line() -> None:
    with pytest.raises(InputError) as e:
        parse_request_text('{"op": "robot_out",\n "robot": }', "request")
    assert e.value.field == "line 2" and "invalid JSON" in e.value.message


@pytest.mark.parametrize("doc,known,field,message", [
    ({"op": "cancel_task", "task": "T9"}, set(), "task", "no task 'T9'"),
    ({"op": "set_priority", "task": "T9", "priority": "low"}, set(), "task", "no task 'T9'"),
    ({"op": "robot_out", "robot": "R9"}, None, "robot", "no robot 'R9'"),
    ({"op": "robot_in", "robot": "R9"}, None, "robot", "no robot 'R9'"),
    ({"op": "add_task", "task": {"id": "T1", "skills": ["driving"], "target": [1, 2]}},
     None, "task.id", "task 'T1' exists already"),
    ({"op": "add_task", "task": {"id": "T8", "skills": ["driving"], "target": [1, 2]}},
     {"T8"}, "task.id", "task 'T8' exists already"),
    ({"op": "add_task", "task": {"id": "T9", "skills": ["welding"], "target": [1, 2]}},
     None, "task.skills", "unknown skill 'welding'"),
    ({"op": "add_task", "task": {"id": "T9", "skills": ["driving"], "target": [40, 2]}},
     None, "task.target", "[40.0, 2.0] is outside the map bounds [[-30.0, -30.0], [30.0, 30.0]]"),
    ({"op": "add_task", "task": {"id": "T9", "skills": ["driving"], "target": [4, 2],
                                 "deliver_to": [5, 6]}},
     "walled", "task.deliver_to", "[5.0, 6.0] lies inside a known obstacle"),
    ({"op": "add_task", "task": {"id": "T9", "skills": ["driving"], "target": [4, 2],
                                 "release": "completed:T7"}},
     None, "task.release", "names unknown task 'T7'"),
    ({"op": "add_task", "task": {"id": "T9", "skills": ["driving"], "target": [4, 2],
                                 "release": "found:T2"}},
     None, "task.release", "found:T2 needs a task the mission searches with"),
])
def test_requests_are_checked_against_the_mission_and_the_tasks_added(
        doc: dict[str, Any], known: set[str] | str | None, field: str, message: str) -> None:
    m = mission("ch8_distributed")
    if known == "walled":                   # a known obstacle on the map
        assert m.map is not None
        m = m.model_copy(update={"map": m.map.model_copy(update={"obstacles": (
            Box(min=(4.0, 4.0), max=(8.0, 8.0)),)})})
        known = None
    req = parse_request(doc, "console")
    with pytest.raises(InputError) as e:
        check_request(req, m, known, "console")
    assert (e.value.field, e.value.source) == (field, "console")
    assert message in e.value.message


def test_a_task_added_before_can_be_cancelled_and_the_robots_judge_what_the_caller_cannot(
        ) -> None:
    m = mission("ch8_distributed")
    cancel = parse_request({"op": "cancel_task", "task": "T9"}, "console")
    assert check_request(cancel, m, {"T9"}, "console") is cancel
    assert check_request(cancel, m, None, "console") is cancel     # left for the robots
    after = parse_request({"op": "add_task", "task": {
        "id": "T10", "skills": ["driving"], "target": [1, 1], "release": "completed:T9"}}, "c")
    assert check_request(after, m, {"T9"}, "c") is after


# ------------------------------------------------------------------ mission files
def test_scheduled_requests_in_a_mission_file_are_validated_at_load_time() -> None:
    add = {"at": 10, "op": "add_task", "task": {"id": "T9", "skills": ["driving"],
                                                 "target": [5, 5]}}
    m = team("distributed", [{"id": "T1", "skills": ["driving"], "target": [5, 20]}],
             [add, {"at": 20, "op": "cancel_task", "task": "T9"},
              {"at": 1, "op": "robot_out", "robot": "R3", "id": "out-3"}])
    assert [r.id for r in m.requests] == ["scheduled-1", "scheduled-2", "out-3"]
    assert [t.id for t in m.scheduled_tasks] == ["T9"]
    cases = [
        ([{**add, "at": 30}, {"at": 20, "op": "cancel_task", "task": "T9"}],
         "requests[1].task: no task 'T9'"),                  # cancelled before it exists
        ([add, {**add, "at": 12}], "requests[1].task.id: task 'T9' exists already"),
        ([{"at": 3, "op": "robot_out", "robot": "R7"}], "requests[0].robot: no robot 'R7'"),
        ([{"op": "robot_out", "robot": "R1"}], "requests[0].at: a scheduled request needs 'at'"),
        ([{**add, "id": "x"}, {"at": 4, "op": "robot_in", "robot": "R1", "id": "x"}],
         "duplicate request id 'x'"),
        ([{**add, "task": {"id": "T1", "skills": ["driving"], "target": [5, 5]}}],
         "requests[0].task.id: task 'T1' exists already"),
    ]
    for reqs, message in cases:
        with pytest.raises(InputError) as e:
            team("distributed", [{"id": "T1", "skills": ["driving"], "target": [5, 20]}], reqs)
        assert message in str(e.value), (reqs, str(e.value))
    with pytest.raises(InputError) as e:
        team("distributed", [{"id": "T1", "skills": ["driving"], "target": [5, 20]}],
             [{**add, "task": {**add["task"], "priority": "urgent"}}])
    assert "test: requests[0].task.priority: Input should be" in str(e.value)
    with pytest.raises(InputError) as e:        # where it lies: as for the mission's tasks
        team("distributed", [{"id": "T1", "skills": ["driving"], "target": [5, 20]}],
             [{**add, "task": {**add["task"], "target": [5, 99]}}])
    assert str(e.value) == ("test: requests[0].task.target: [5.0, 99.0] is outside the map "
                            "bounds [[-30.0, -30.0], [30.0, 30.0]]")


def test_the_area_of_a_mission_without_a_map_covers_its_scheduled_tasks() -> None:
    doc = team_doc("distributed", [{"id": "T1", "skills": ["driving"], "target": [5, 5]}],
                   [{"at": 1, "op": "add_task", "task": {"id": "T9", "skills": ["driving"],
                                                         "target": [40, -3]}}])
    del doc["map"]
    m = mission_from_document(doc, "test")
    assert m.open_area_bounds() == ((-15, -15), (45, 10))
    r = run_mission(m, seed=0)
    assert_clean(r)
    assert set(r.completed) == {"T1", "T9"}


# ------------------------------------------------------------------ the sender
def test_the_sender_retries_each_robot_until_it_acknowledges_and_stops_there() -> None:
    """A robot that answers only the third copy it gets; another that answers at once."""
    m = mission("ch8_distributed")
    rt = SimRuntime()
    got: dict[str, int] = {}

    def robot(rid: str, answer_from: int) -> None:
        def on_request(msg: Message) -> None:
            got[rid] = got.get(rid, 0) + 1
            if got[rid] >= answer_from:
                rt.publish(Message(Performative.AGREE, f"{rid}/requests", OPS_ACK,
                                   {"request": msg.content["request"]["id"], "robot": rid,
                                    "status": "applied"}, msg.content["reply_to"]))
        rt.subscribe(f"{rid}/exchange", OPS_REQUEST, on_request)
    for r in m.robots:
        robot(r.id, 3 if r.id == "R4" else 1)
    events: list[tuple[str, dict[str, Any]]] = []
    sender = RequestSender(rt, m, "test", retry=0.5, tries=20,
                           emit=lambda k, d: events.append((k, d)))
    rid = sender.submit(RobotOut(robot="R4", id="out-4"))
    rt.run(until=20.0)
    assert sender.finished(rid) and sender.acknowledged(rid) == {r.id for r in m.robots}
    assert got["R4"] == 3 and got["R1"] == 1      # retries only to who had not answered
    assert sender.tries(rid) == 3
    assert [k for k, _ in events] == ["request_sent", "request_done"]
    # the third copy leaves at t=1.0; it and its ack take 0.005 s each
    assert events[1][1]["missing"] == [] and events[1][1]["t"] == pytest.approx(1.0 + 2 * 0.005)


def test_the_sender_gives_up_after_its_tries_and_forgets_robots_that_are_gone() -> None:
    from bnmrta.runtime.wire import liveliness_message

    m = mission("ch8_distributed")
    rt = SimRuntime()
    sender = RequestSender(rt, m, "test", retry=0.5, tries=4)
    rid = sender.submit(RobotOut(robot="R4"))
    rt.run(until=10.0)
    assert sender.finished(rid) and sender.tries(rid) == 4 and sender.acknowledged(rid) == set()
    assert sender.outstanding(rid) == {r.id for r in m.robots}
    # presence (what a live runtime delivers): once it reports robots, only those alive count
    assert sender.seen() == set()
    rt.publish(liveliness_message("R1", True, rt.now()))
    rt.run(until=11.0)
    assert sender.alive() == {"R1"} and sender.seen() == {"R1"}
    again = sender.submit(RobotOut(robot="R3"))
    rt.publish(liveliness_message("R1", False, rt.now()))
    rt.run(until=12.0)
    assert sender.alive() == set() and sender.finished(again)   # nobody left to wait for
    assert sender.tries(again) == 1


# ------------------------------------------------------------------ whole missions
FAR = {"id": "T1", "skills": ["driving"], "target": [0, 25], "priority": "high"}


@pytest.mark.parametrize("setup", SETUPS)
def test_a_task_added_at_t10_is_allocated_and_completed(setup: str) -> None:
    add = {"at": 10, "op": "add_task", "id": "add-9",
           "task": {"id": "T9", "skills": ["driving"], "target": [-20, -5]}}
    r = run_mission(team(setup, [FAR], [add]), seed=0)
    assert_clean(r)
    assert set(r.completed) == {"T1", "T9"} and set(r.added) == {"T9"}
    assert r.added["T9"].target == (-20.0, -5.0)
    first = next(p for p in r.processes if "T9" in p.tasks)
    assert first.announced_at > 10.0 and first.assignments["T9"] == ("R3",)   # the nearest
    assert r.completed["T9"][0] > first.t
    received = [e["robot"] for e in r.events if e["kind"] == "request_received"]
    assert sorted(received) == ["R1", "R2", "R3", "R4"]
    done = next(e for e in r.events if e["kind"] == "request_done")
    assert done["acknowledged"] == ["R1", "R2", "R3", "R4"] and done["missing"] == []


@pytest.mark.parametrize("setup", SETUPS)
def test_a_cancelled_held_task_is_abandoned_never_completed_and_the_mission_succeeds(
        setup: str) -> None:
    near = {"id": "T2", "skills": ["driving"], "target": [-10, -20], "release": "t=6"}
    r = run_mission(team(setup, [FAR, near], [{"at": 4, "op": "cancel_task", "task": "T1"}]),
                    seed=0)
    assert_clean(r)
    holder = started(r, "T1")
    assert holder and holder[0][0] < 4.0                       # under way when cancelled
    abandoned = [e for e in r.events if e["kind"] == "task_abandoned" and e["task"] == "T1"]
    assert [(e["robot"], e["reason"]) for e in abandoned] == [(holder[0][1], "cancelled")]
    assert abandoned[0]["t"] == pytest.approx(4.0, abs=0.1)
    assert "T1" not in r.completed and set(r.cancelled) == {"T1"}
    assert set(r.completed) == {"T2"}
    assert all("T1" not in p.tasks for p in r.processes if p.announced_at > 4.01)
    # the robot that stopped stands where it was stopped, short of the target
    last = [(x, y) for t, rid, x, y in r.trajectory if rid == holder[0][1] and t <= 6.0][-1]
    assert last[1] < 25.0 - 5.0


@pytest.mark.parametrize("setup", SETUPS)
def test_a_priority_change_flips_a_rule_vi_decision(setup: str) -> None:
    """Only R2 has an arm: at t=5 it holds TA (high) when TB (low) is released, and Rule VI
    keeps it on TA. With TA lowered and TB raised at t=2, the same process gives it TB."""
    ta = {"id": "TA", "skills": ["driving", "arm"], "target": [25, 25], "priority": "high"}
    tb = {"id": "TB", "skills": ["driving", "arm"], "target": [25, -25], "priority": "low",
          "release": "t=5"}
    flip = [{"at": 2, "op": "set_priority", "task": "TA", "priority": "low"},
            {"at": 2, "op": "set_priority", "task": "TB", "priority": "high"}]

    def at_release(r: MissionResult) -> dict[str, tuple[str, ...]]:
        return next(p for p in r.processes if "TB" in p.tasks).assignments

    plain = run_mission(team(setup, [ta, tb], []), seed=0)
    assert_clean(plain)
    assert at_release(plain) == {"TA": ("R2",)}
    flipped = run_mission(team(setup, [ta, tb], flip), seed=0)
    assert_clean(flipped)
    assert at_release(flipped) == {"TB": ("R2",)}
    changed = {(e["robot"], e["task"], e["priority"]) for e in flipped.events
               if e["kind"] == "priority_changed"}
    assert changed == {(f"R{i}", t, p) for i in range(1, 5)
                       for t, p in (("TA", "low"), ("TB", "high"))}
    # R2 left TA for TB, and did TA after it (TB's completion re-offered it)
    assert [t for _, t in sorted((e["t"], e["task"]) for e in flipped.events
                                 if e["kind"] == "task_completed")] == ["TB", "TA"]


@pytest.mark.parametrize("setup", SETUPS)
def test_a_robot_out_of_service_is_not_allocated_until_it_is_returned(setup: str) -> None:
    """R3 holds T1 when it is taken out at t=2: T1 goes to another robot, and R3 is given
    nothing (not T2, the nearest to it) until it is back at t=25; then it takes T3."""
    t1 = {"id": "T1", "skills": ["driving"], "target": [-10, 22]}   # R3's (a lower cost bin)
    t2 = {"id": "T2", "skills": ["driving"], "target": [-14, 1], "release": "t=4"}
    t3 = {"id": "T3", "skills": ["driving"], "target": [-12, 2], "release": "t=26"}
    reqs = [{"at": 2, "op": "robot_out", "robot": "R3"},
            {"at": 25, "op": "robot_in", "robot": "R3"}]
    r = run_mission(team(setup, [t1, t2, t3], reqs), seed=0)
    assert_clean(r)
    assert started(r, "T1")[0][1] == "R3"
    assert [(e["task"], e["reason"]) for e in r.events
            if e["kind"] == "task_abandoned" and e["robot"] == "R3"] == [("T1", "out of service")]
    out = [p for p in r.processes if 2.01 < p.announced_at < 25.0]
    assert out and all("R3" not in rs for p in out for rs in p.assignments.values())
    assert all(max(p.rates[p.robots.index("R3")], default=0.0) == 0.0
               for p in out if "R3" in p.robots)                # it bids nothing
    assert started(r, "T1")[-1][1] != "R3" and started(r, "T2")[0][1] != "R3"
    assert started(r, "T3") == [(started(r, "T3")[0][0], "R3")]
    assert started(r, "T3")[0][0] > 26.0
    assert set(r.completed) == {"T1", "T2", "T3"}


LOSSY = {"delay": 0.01, "jitter": 0.03, "drop": 0.3, "duplicate": 0.2}
SEEDS = range(5)


@pytest.mark.parametrize("setup", SETUPS)
def test_added_tasks_are_completed_exactly_once_on_a_lossy_network(setup: str) -> None:
    """15 runs (3 set-ups x 5 seeds) with 30 % of the messages between robots lost and 20 %
    repeated: in every one the two added tasks are completed, each exactly once, and the
    cancelled one never."""
    reqs = [{"at": 10, "op": "add_task", "task": {"id": "T9", "skills": ["driving"],
                                                   "target": [-20, -5]}},
            {"at": 12, "op": "add_task", "task": {"id": "T10", "skills": ["driving"],
                                                   "target": [20, -20], "priority": "low"}},
            {"at": 3, "op": "cancel_task", "task": "T2"}]
    tasks = [FAR, {"id": "T2", "skills": ["driving"], "target": [15, 15]}]
    for seed in SEEDS:
        r = run_mission(team(setup, tasks, reqs, network=LOSSY), seed=seed)
        assert r.network["dropped"] > 20 and r.network["duplicated"] > 10, r.network
        assert {t: len(ts) for t, ts in r.completed.items()} == {"T1": 1, "T9": 1, "T10": 1}
        assert set(r.cancelled) == {"T2"} and set(r.added) == {"T9", "T10"}
        # every invariant, including no task executed by more robots than its team at any
        # instant (a holder taken for dead while its poses were lost releases before a new
        # team starts)
        assert r.violations == [], r.violations


def test_added_tasks_count_in_the_invariants() -> None:
    from bnmrta.mission.monitor import check_invariants
    from bnmrta.mission.result import MrtaProcess

    spec = Task(id="T9", robots=2, skills=("driving",), target=(1.0, 1.0))
    events = [{"kind": "task_added", "t": 1.0, "robot": "R1", "task": "T9",
               "spec": spec.model_dump(mode="json")}]
    p = MrtaProcess(process="1:R1", t=2.0, announced_at=1.9, auctioneer="R1", reasons=(),
                    tasks=("T9",), robots=("R1", "R2", "R3"), rates=((0.5,), (0.5,), (0.5,)),
                    assignments={"T9": ("R1", "R2", "R3")}, missing=(), kept={},
                    solver="exact", optimal=True)
    m = mission("ch8_distributed")
    assert check_invariants(m, [p], {"T9": [5.0, 6.0]}, events) == [
        "process 1:R1: task T9 has 3 robots, needs 2", "task T9 completed 2 times"]
