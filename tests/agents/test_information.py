"""The information agency: retried and replayed awards (issue 13, item 1); the request intake
(`RequestAgent`) and task-list fusion of what the operator changed: duplicates and replays,
requests that arrive before the task they name, a robot that missed the operator and learns
from a peer, a cancel that nothing undoes, the latest priority change winning wherever it
arrives first."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bnmrta.agents.framework import RobotNode
from bnmrta.agents.settings import Settings
from bnmrta.core.domain import AddTask, CancelTask, Mission, SetPriority, Task
from bnmrta.io.tables_file import mission_tables
from bnmrta.kb import KnowledgeBase
from bnmrta.mission import run_mission
from bnmrta.mission.monitor import Monitor
from bnmrta.mission.node import assemble_robot
from bnmrta.mission.requests import RequestSender
from bnmrta.runtime.base import Message, Performative
from bnmrta.runtime.sim import SimRuntime
from bnmrta.topics import ACK, AWARD, EXECUTE, OPS_ACK, OPS_REQUEST, TASKS
from bnmrta.world.sim import World
from bnmrta.world.travel import GridCache
from tests.mission.conftest import mission
from tests.mission.test_requests import FAR, team

from .conftest import award


@dataclass
class SimTeam:
    """A simulated team whose runtime the test holds (what `run_mission` builds inside)."""

    rt: SimRuntime
    monitor: Monitor
    nodes: dict[str, RobotNode]
    kbs: dict[str, KnowledgeBase]
    events: list[dict[str, Any]] = field(default_factory=list)

    def of(self, kind: str, **match: Any) -> list[dict[str, Any]]:
        return [e for e in self.monitor.events if e["kind"] == kind
                and all(e.get(k) == v for k, v in match.items())]


@pytest.fixture
def sim_team(tmp_path: Path) -> Iterator[Any]:
    made: list[SimTeam] = []

    def make(m: Mission, seed: int = 0) -> SimTeam:
        rt = SimRuntime(m.network, seed=seed)
        world = World(m, rt, np.random.default_rng(seed))
        monitor = Monitor(m, rt, None)
        cfg = Settings.from_mission(m, mission_tables(m))
        grids = GridCache(m)
        t = SimTeam(rt, monitor, {}, {})
        for r in m.robots:
            a = assemble_robot(m, r.id, rt, world.hardware(r.id), monitor.emit,
                               kb_path=tmp_path / f"{len(made)}-{r.id}.sqlite", settings=cfg,
                               grids=grids, durable=False)
            t.nodes[r.id], t.kbs[r.id] = a.node, a.kb
        for n in t.nodes.values():
            n.start()
        monitor.schedule_releases()
        made.append(t)
        return t
    yield make
    for t in made:
        for kb in t.kbs.values():
            kb.close()


def operator_says(rt: SimRuntime, req: AddTask | CancelTask | SetPriority, issued: float,
                  to: str | None = None, sender: str = "operator/test") -> None:
    """One copy of a request, as a sender publishes it."""
    rt.publish(Message(Performative.REQUEST, sender, OPS_REQUEST,
                       {"request": req.model_dump(mode="json", exclude={"at"}),
                        "issued": issued, "reply_to": sender}, receiver=to))


def acks_of(rt: SimRuntime) -> list[dict[str, Any]]:
    got: list[dict[str, Any]] = []
    rt.subscribe("operator/test", OPS_ACK, lambda m: got.append(dict(m.content)))
    return got


T9 = Task(id="T9", skills=("driving",), target=(-20.0, -5.0))


def test_duplicates_and_replays_are_taken_in_once_and_every_copy_is_acknowledged(
        sim_team: Any) -> None:
    """Every message between nodes is doubled by the network, and the operator sends the same
    request again once the first round finished (a replay): one task each, four acks each."""
    m = team("distributed", [FAR], [], network={"delay": 0.005, "duplicate": 1.0})
    t = sim_team(m)
    sender = RequestSender(t.rt, m, "test")
    req = AddTask(task=T9, id="add-9")
    t.rt.call_later(5.0, lambda: sender.submit(req))
    t.rt.run(until=7.0)
    assert sender.finished("add-9")
    first = {r: a.status for r, a in sender.acks("add-9").items()}
    assert first == {f"R{i}": "applied" for i in range(1, 5)}
    sender.submit(req)                       # the same request (same id) once more
    t.rt.run(until=9.0)
    assert {r: a.status for r, a in sender.acks("add-9").items()} == {
        f"R{i}": "duplicate" for i in range(1, 5)}
    assert sorted(e["robot"] for e in t.of("task_added", task="T9")) == ["R1", "R2", "R3", "R4"]
    for rid, kb in t.kbs.items():
        assert [r["id"] for r in kb.requests()] == ["add-9"], rid
        assert kb.task_record("T9").added == "add-9"


def test_a_request_naming_a_task_not_known_yet_waits_for_it(sim_team: Any) -> None:
    """The cancel of T9 overtakes its addition (the operator's first copy of the addition is
    lost): each robot defers the cancel and applies it the moment it learns T9."""
    m = team("distributed", [FAR], [])
    t = sim_team(m)
    got = acks_of(t.rt)
    t.rt.call_later(3.0, lambda: operator_says(t.rt, CancelTask(task="T9", id="c9"), 3.0))
    t.rt.call_later(4.0, lambda: operator_says(t.rt, AddTask(task=T9, id="a9"), 2.5))
    t.rt.run(until=8.0)
    assert sorted((a["request"], a["robot"], a["status"]) for a in got) == sorted(
        [("c9", f"R{i}", "deferred") for i in range(1, 5)]
        + [("a9", f"R{i}", "applied") for i in range(1, 5)])
    for kb in t.kbs.values():
        assert kb.task_state("T9")[0] == "cancelled"
        assert {r["id"]: r["status"] for r in kb.requests()} == {"c9": "applied",
                                                                  "a9": "applied"}
    assert all("T9" not in p.get("tasks", []) for p in t.of("allocation"))


def test_a_robot_that_missed_the_operator_learns_the_task_from_a_peer() -> None:
    """R3's request agent is dead before T9 is added: R3 never takes the operator's message in
    (it never acknowledges), yet learns T9 from the auctioneer's announcement, bids for it as
    the nearest robot, and completes it."""
    m = team("distributed", [FAR], [{"at": 10, "op": "add_task", "id": "add-9",
                                     "task": T9.model_dump(mode="json")}])
    r = run_mission(m, seed=0, kills=[(9.0, "R3", "requests")])
    assert r.success and r.violations == [], r.verdict
    learned = [(e["robot"], e["via"]) for e in r.events if e["kind"] == "task_added"]
    assert sorted(learned) == [("R1", "request"), ("R2", "request"), ("R3", "fusion"),
                               ("R4", "request")]
    assert [e["robot"] for e in r.events if e["kind"] == "task_completed"
            and e["task"] == "T9"] == ["R3"]
    # (the operator is still retrying R3 when the mission ends: it never heard from it)
    assert sorted(e["robot"] for e in r.events if e["kind"] == "request_received") == [
        "R1", "R2", "R4"]
    assert not any(e["kind"] == "request_done" for e in r.events)


def test_a_request_whose_task_a_peer_announced_first_is_applied_another_with_it_duplicate(
        sim_team: Any) -> None:
    """add-9 reaches R1 alone; the MRTA process it starts announces T9 (with the request that
    added it) to everyone. Its copy reaching R2 afterwards finds its own task there: applied
    (what the operator asked for is in R2's knowledge base); another request adding the same
    task (add-10, to R3) is a duplicate."""
    m = team("distributed", [FAR], [])
    t = sim_team(m)
    got = acks_of(t.rt)
    t.rt.call_later(3.0, lambda: operator_says(t.rt, AddTask(task=T9, id="add-9"), 3.0, "R1"))
    t.rt.run(until=3.5)
    assert {rid: kb.task_record("T9").added for rid, kb in t.kbs.items()} == {
        f"R{i}": "add-9" for i in range(1, 5)}
    operator_says(t.rt, AddTask(task=T9, id="add-9"), 3.0, "R2")
    operator_says(t.rt, AddTask(task=T9, id="add-10"), 3.6, "R3")
    t.rt.run(until=4.0)
    assert sorted((a["request"], a["robot"], a["status"], a["message"]) for a in got) == [
        ("add-10", "R3", "duplicate", "task known already"),
        ("add-9", "R1", "applied", ""),
        ("add-9", "R2", "applied", "task learned from a peer first")]
    assert [e["via"] for e in t.of("task_added", robot="R2")] == ["fusion"]


def test_fusion_never_undoes_a_cancel(sim_team: Any) -> None:
    """After T1 is cancelled, a robot's stale task list saying "released" reaches everyone."""
    m = team("distributed", [FAR], [])
    t = sim_team(m)
    t.rt.call_later(3.0, lambda: operator_says(t.rt, CancelTask(task="T1", id="c1"), 3.0))
    t.rt.call_later(5.0, lambda: t.rt.publish(Message(
        Performative.INFORM, "R4/exchange", TASKS, {"statuses": {"T1": ["released", None]},
                                                    "robot": "R4"})))
    t.rt.run(until=8.0)
    assert {rid: kb.task_state("T1")[0] for rid, kb in t.kbs.items()} == {
        f"R{i}": "cancelled" for i in range(1, 5)}
    abandoned = t.of("task_abandoned", task="T1")
    assert len(abandoned) == 1 and abandoned[0]["reason"] == "cancelled"


def test_the_latest_priority_change_wins_in_whatever_order_it_arrives(sim_team: Any) -> None:
    """Two changes of T1's priority: R1 and R2 get the later one first, R3 and R4 the earlier
    one first. Everyone ends with the later one, and R1's task list carries it to a robot that
    had neither (a fresh knowledge base fusing it)."""
    m = team("distributed", [FAR], [])
    t = sim_team(m)
    early = SetPriority(task="T1", priority="low", id="p-early")
    late = SetPriority(task="T1", priority="medium", id="p-late")

    def send() -> None:
        for rid, order in (("R1", (late, early)), ("R2", (late, early)),
                           ("R3", (early, late)), ("R4", (early, late))):
            for req in order:
                operator_says(t.rt, req, 1.0 if req is early else 2.0, to=rid)
    t.rt.call_later(3.0, send)
    t.rt.run(until=5.0)
    assert {rid: kb.task("T1").priority.value for rid, kb in t.kbs.items()} == {
        f"R{i}": "medium" for i in range(1, 5)}
    assert {rid: kb.task_record("T1").rev for rid, kb in t.kbs.items()} == {
        f"R{i}": (2.0, "p-late") for i in range(1, 5)}
    from bnmrta.agents.information import fuse_statuses, task_list

    entry = task_list(t.kbs["R1"], ["T1"])["T1"]
    assert entry[2]["rev"] == [2.0, "p-late"] and entry[2]["spec"]["priority"] == "medium"
    fresh = sim_team(team("distributed", [FAR], []))
    agent = fresh.nodes["R2"].agent("task_list")
    fuse_statuses(agent, {"T1": entry})
    assert fresh.kbs["R2"].task("T1").priority.value == "medium"
    older = {**entry[2], "rev": [1.0, "p-early"], "spec": {**entry[2]["spec"],
                                                            "priority": "low"}}
    fuse_statuses(agent, {"T1": [*entry[:2], older]})
    assert fresh.kbs["R2"].task("T1").priority.value == "medium"   # older: ignored


def test_requests_that_are_wrong_at_the_robots_are_refused_and_others_ignored(
        sim_team: Any) -> None:
    """An addition whose id a mission task has (sent without the operator's own check), and a
    request from an endpoint that is not an operator's."""
    m = team("distributed", [FAR], [])
    t = sim_team(m)
    got = acks_of(t.rt)
    clash = AddTask(task=T9.model_copy(update={"id": "T1"}), id="clash")
    t.rt.call_later(2.0, lambda: operator_says(t.rt, clash, 2.0))
    t.rt.call_later(2.5, lambda: operator_says(t.rt, CancelTask(task="T1", id="x"), 2.5,
                                               sender="R2/planning"))
    t.rt.run(until=4.0)
    assert sorted((a["robot"], a["status"], a["field"]) for a in got) == [
        (f"R{i}", "refused", "task.id") for i in range(1, 5)]
    assert "exists already" in got[0]["message"]
    for kb in t.kbs.values():
        assert kb.task("T1").target == (0.0, 25.0) and kb.task_state("T1")[0] != "cancelled"
        assert [r["id"] for r in kb.requests()] == ["clash"]


def test_a_retried_award_after_the_task_is_done_is_only_acknowledged(solo: Any) -> None:
    """Robot 3 did Task 1; a retried copy of the award that gave it Task 1 arrives (its first
    acknowledgement was lost). Adopting it again made Robot 3's knowledge base say it holds
    Task 1 once more, which its poses then told the auctioneer."""
    r3 = solo(mission("ch8_centralized"), "R3")
    content = award("1:R1", {"T1": ["R3"], "T3": ["R6"]}, bidders=["R3", "R6"])
    r3.tell(AWARD, content, performative=Performative.ACCEPT)
    r3.run(0.5)
    r3.tell(EXECUTE, {"process": "1:R1", "reply_to": "R1/task_allocation"},
            performative=Performative.REQUEST)
    r3.run(9.0)
    assert len(r3.kinds("task_completed", task="T1")) == 1
    assert r3.kb.robot_record("R3").task is None
    acks = sum(1 for m in r3.sent if m.topic == ACK and not m.content.get("execute"))
    r3.tell(AWARD, content, performative=Performative.ACCEPT)      # the retried copy
    r3.run(9.5)
    assert r3.kb.robot_record("R3").task is None
    assert r3.kb.robot_record("R6").task == "T3"
    assert sum(1 for m in r3.sent if m.topic == ACK and not m.content.get("execute")) == acks + 1


def test_map_update_files_what_the_map_lacks_and_nothing_it_holds(tmp_path: Path) -> None:
    """Scanned parts inside a box of the map (within 1e-6) add nothing, scan after scan; a
    part outside one is filed once, announced on the local bus and sent to the team; a box
    without an area is refused (a `Box` is validated) even where the map holds it."""
    from bnmrta.agents.framework import RobotContext
    from bnmrta.agents.information import MapUpdateAgent
    from bnmrta.core.domain import Box

    m = mission("ch8_distributed")
    rt = SimRuntime()
    kb = KnowledgeBase(tmp_path / "R1.sqlite", "R1")
    kb.add_obstacles([Box(min=(0.0, 0.0), max=(10.0, 4.0))], "map", 0.0)
    ctx = RobotContext("R1", rt, kb, Settings.from_mission(m, mission_tables(m)))
    agent = MapUpdateAgent(ctx)
    agent.start()
    heard: list[Message] = []
    rt.subscribe("R1/planning", "local/map/changed", heard.append)
    rt.subscribe("R1/exchange", "local/send", heard.append)

    def scan(*boxes: tuple[tuple[float, float], tuple[float, float]]) -> None:
        rt.publish(Message(Performative.INFORM, "R1/sensor", "local/sensor/scan",
                           {"boxes": [[list(lo), list(hi)] for lo, hi in boxes]}, "R1"))
        rt.run()

    for _ in range(2):
        scan(((2.0, 1.0), (5.0, 4.0000005)), ((-1e-7, 0.0), (3.0, 3.0)))
    assert heard == [] and len(kb.obstacles()) == 1
    scan(((2.0, 1.0), (5.0, 4.0000005)), ((9.0, 3.0), (12.0, 5.0)))
    assert [b.min + b.max for b in kb.obstacles()] == [(0.0, 0.0, 10.0, 4.0),
                                                      (9.0, 3.0, 12.0, 5.0)]
    assert [h.topic for h in heard] == ["local/map/changed", "local/send"]
    assert heard[0].content["boxes"] == [[[9.0, 3.0], [12.0, 5.0]]]
    scan(((9.0, 3.0), (12.0, 5.0)))
    assert len(heard) == 2
    with pytest.raises(ValueError, match="must be below"):
        scan(((2.0, 1.0), (2.0, 3.0)))
    kb.close()
