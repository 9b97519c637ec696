"""Auctioneer selection under late copies of old announcements (issue 13, item 1)."""

from __future__ import annotations

from typing import Any

import pytest

from bnmrta.core.domain import Mission
from bnmrta.runtime.base import Message, Performative
from bnmrta.topics import ACK, ANNOUNCE, AWARD, BID, CFP, EXECUTE, NEED, OPS_REQUEST
from tests.mission.conftest import mission


def _cfp(rnd: int, auctioneer: str) -> dict[str, Any]:
    return {"process": f"{rnd}:{auctioneer}", "round": rnd, "auctioneer": auctioneer,
            "tasks": ["T1", "T3"], "statuses": {"T1": ["released", None],
                                                "T3": ["released", None]},
            "reply_to": f"{auctioneer}/task_allocation"}


def test_a_late_copy_of_an_old_announcement_does_not_bring_back_its_auctioneer(
        solo: Any) -> None:
    """Robot 2 was elected after Robot 1 and has announced round 2; a copy of Robot 1's round-1
    announcement arriving now used to make Robot 3 follow Robot 1 again (better ranked), so
    its poses and requests went to a robot that may be gone."""
    r3 = solo(mission("ch8_distributed"), "R3")
    r3.tell(CFP, _cfp(1, "R1"), performative=Performative.CFP, to_all=True)
    r3.run(0.3)
    r3.tell(ANNOUNCE, {"coordinator": "R2", "term": 1}, sender="R2/selection", to_all=True)
    r3.run(0.4)
    r3.tell(CFP, _cfp(2, "R2"), sender="R2/task_allocation", performative=Performative.CFP,
            to_all=True)
    r3.run(0.6)
    assert r3.kb.get_meta("coordinator") == "R2"
    r3.tell(CFP, _cfp(1, "R1"), performative=Performative.CFP, to_all=True)   # the late copy
    r3.run(0.8)
    assert r3.kb.get_meta("coordinator") == "R2"


def _bid(m: Mission, rid: str, process: str, tasks: list[str], **extra: Any) -> dict[str, Any]:
    return {"robot": rid, "tasks": tasks, "rates": [0.5] * len(tasks),
            "robot_state": m.robot(rid).model_dump(mode="json"), "holding": None,
            "statuses": {}, **extra}


def test_a_new_auctioneer_learns_from_the_bids_who_holds_what(solo: Any) -> None:
    """Robot 2, elected after Robot 1 fell silent, missed Robot 1's last award (Robot 4 holds
    Task 3). Robot 4's bid is missing from Robot 2's first process: Robot 4 is out of touch, not
    known to be dead, so Task 3 must stay with it; before, Robot 2 offered it to the bidders
    (and two robots would have driven to it)."""
    m = mission("ch8_distributed")
    r2 = solo(m, "R2")
    cfps: list[Message] = []
    r2.rt.subscribe("R3/test", CFP, cfps.append)
    r2.run(4.6)
    assert r2.kinds("auctioneer_elected")
    (cfp,) = cfps
    pid, tasks = cfp.content["process"], list(cfp.content["tasks"])
    assert "T3" in tasks and r2.kb.robot_record("R4").task is None
    for rid in ("R3", "R5", "R6"):
        extra = {"award_key": [3, 0], "held": {"R4": "T3"}} if rid == "R3" else {}
        r2.tell(BID, {"process": pid, "bids": [_bid(m, rid, pid, tasks, **extra)]},
                sender=f"{rid}/exchange", performative=Performative.PROPOSE)
    r2.run(6.0)
    (alloc,) = r2.kinds("allocation")
    assert alloc["missing"] == ["R1", "R4"]
    assert alloc["kept"] == {"T3": ["R4"]}
    assert alloc["assignments"]["T3"] == ["R4"]
    assert r2.kb.robot_record("R4").task == "T3"


def test_mrta_processes_are_rate_limited(solo: Any) -> None:
    """A trigger every 0.1 s for 20 s (what a task failing at once on every award makes):
    at most `process_burst` processes start within any `process_window` seconds, the other
    triggers merged into them. Item 3's livelock ran one process every 0.08 s."""
    r1 = solo(mission("ch8_centralized"), "R1", process_burst=4, process_window=10.0)
    for k in range(200):
        r1.rt.call_later(0.1 * k, lambda k=k: r1.tell(
            NEED, {"reason": f"task failure {k}", "origin": "R2"}, sender="R2/exchange",
            performative=Performative.REQUEST))
    r1.run(20.0)
    starts = [e["t"] for e in r1.kinds("announcement")]
    assert len(starts) == 8
    assert all(b - a >= 10.0 - 1e-9 for a, b in zip(starts, starts[4:], strict=False))
    assert r1.kinds("processes_throttled")
    def failures(reasons: list[str]) -> list[str]:
        return [r for r in reasons if r.startswith("task failure")]
    merged = [r for e in r1.kinds("announcement") for r in failures(e["reasons"])]
    waiting = failures(r1.node.agent("task_allocation").queue)     # for the next start
    assert len(merged) + len(waiting) == 200 and len(waiting) < 70    # merged, none dropped


def test_an_operators_request_is_not_held_back_by_the_burst_limit(solo: Any) -> None:
    """Issue 12: the burst limit slows a livelock of processes; an operator's request is one
    deliberate event, so its process starts when the auctioneer takes it in even with the
    burst used up (it counts in the burst: the next trigger waits the longer for it)."""
    r1 = solo(mission("ch8_centralized"), "R1", process_burst=4, process_window=10.0)
    for k in range(40):
        r1.rt.call_later(30.0 + 0.1 * k, lambda k=k: r1.tell(
            NEED, {"reason": f"task failure {k}", "origin": "R2"}, sender="R2/exchange",
            performative=Performative.REQUEST))
    r1.run(35.0)
    assert r1.kinds("processes_throttled")
    before = len(r1.kinds("announcement"))
    r1.rt.call_later(0.0, lambda: _add_task(r1, "T9"))
    r1.run(36.0)
    (got,) = r1.kinds("request_received", request="add-T9")
    ann = r1.kinds("announcement")[before:]
    assert len(ann) == 1 and "T9" in ann[0]["tasks"]
    assert ann[0]["t"] == pytest.approx(got["t"], abs=1e-9)
    starts = [e["t"] for e in r1.kinds("announcement") if e["t"] >= 30.0]
    r1.run(50.0)
    later = [e["t"] for e in r1.kinds("announcement") if e["t"] > ann[0]["t"]]
    # the request's start counts: the next start keeps 4 starts within any 10 s after it
    assert later and later[0] >= starts[-4] + 10.0 - 1e-9


def _bidding(solo: Any) -> tuple[Any, int, dict[str, Any]]:
    """A Chapter 8 auctioneer at t = 30.2 s with a process collecting bids (a task failure's):
    the auctioneer, how many announcements came before, and the process's announcement."""
    r1 = solo(mission("ch8_centralized"), "R1")
    r1.run(30.0)
    before = len(r1.kinds("announcement"))
    r1.rt.call_later(0.0, lambda: r1.tell(NEED, {"reason": "task failure", "origin": "R2"},
                                          sender="R2/exchange",
                                          performative=Performative.REQUEST))
    r1.run(30.2)
    (first,) = r1.kinds("announcement")[before:]
    return r1, before, first


def test_an_operators_request_supersedes_a_process_still_collecting_bids(solo: Any) -> None:
    """Issue 12: a request that comes while the open process collects bids does not wait for
    it to award and execute: that process is dropped (`process_aborted`) and the request's
    starts when the auctioneer takes it in, offering the dropped one's tasks too, its reasons
    first. Nobody bids here: the request's process closes its bidding after the window."""
    r1, before, first = _bidding(solo)
    r1.rt.call_later(0.0, lambda: _add_task(r1, "T9"))
    r1.run(33.0)
    (got,) = r1.kinds("request_received", request="add-T9")
    first_again, new = r1.kinds("announcement")[before:before + 2]
    assert first_again == first and new["t"] == pytest.approx(got["t"], abs=1e-9)
    assert new["reasons"][0] == "task failure" and "T9" in new["tasks"]
    assert set(first["tasks"]) < set(new["tasks"])
    assert r1.kinds("process_aborted", process=first["process"])
    allocated = [e["process"] for e in r1.kinds("allocation")]
    assert first["process"] not in allocated and new["process"] in allocated


def test_requests_faster_than_a_bid_window_do_not_drop_each_others_processes(
        solo: Any) -> None:
    """A process started for an operator's request is not superseded by the next request:
    twelve requests 0.25 s apart (the bid window is 1 s) drop the process that was bidding
    when the first came, and no other; the request processes each close their bidding and
    allocate, and every requested task is offered. (Without the rule every request dropped
    the one before and nothing was allocated until the flood ended.)"""
    r1, before, first = _bidding(solo)
    for k in range(12):
        r1.rt.call_later(0.25 * k, lambda k=k: _add_task(r1, f"T{20 + k}"))
    r1.run(33.0)
    flood_end = 30.2 + 0.25 * 11
    aborted = [e["process"] for e in r1.kinds("process_aborted")]
    assert aborted == [first["process"]]
    allocated = [e for e in r1.kinds("allocation") if e["t"] <= flood_end]
    assert len(allocated) >= 2             # the flood's processes award while it lasts
    r1.run(45.0)
    offered = {t for e in r1.kinds("announcement")[before:] for t in e["tasks"]}
    assert {f"T{20 + k}" for k in range(12)} <= offered
    assert r1.kinds("process_aborted") == r1.kinds("process_aborted")[:1]


class Team:
    """The rest of a team as the test plays it for one auctioneer: every robot of `rates`
    bids on every CFP with those rates (saying what it holds), and acknowledges every award
    unless it is `deaf`."""

    def __init__(self, auctioneer: Any, rates: dict[str, dict[str, float]]) -> None:
        self.a, self.rates = auctioneer, rates
        self.holding: dict[str, str | None] = {}
        self.deaf: set[str] = set()
        self.executes: list[tuple[str, dict[str, Any]]] = []
        self.m = auctioneer.node.ctx.settings.mission
        auctioneer.rt.subscribe("R2/team", CFP, self._cfp)
        for rid in rates:
            auctioneer.rt.subscribe(f"{rid}/team", AWARD,
                                    lambda msg, rid=rid: self._award(rid, msg))
            auctioneer.rt.subscribe(f"{rid}/team", EXECUTE,
                                    lambda msg, rid=rid: self.executes.append(
                                        (rid, dict(msg.content))))

    def _cfp(self, msg: Message) -> None:
        c = msg.content
        for rid, row in self.rates.items():
            bid = _bid(self.m, rid, c["process"], list(c["tasks"]),
                       holding=self.holding.get(rid))
            bid["rates"] = [row.get(t, 0.0) for t in c["tasks"]]
            self.a.tell(BID, {"process": c["process"], "bids": [bid]},
                        sender=f"{rid}/exchange", performative=Performative.PROPOSE)

    def _award(self, rid: str, msg: Message) -> None:
        if rid in self.deaf:
            return
        mine = next((t for t, rs in msg.content["assignments"].items() if rid in rs), None)
        self.holding[rid] = mine
        self.a.tell(ACK, {"process": msg.content["process"], "robot": rid, "holding": mine},
                    sender=f"{rid}/exchange", performative=Performative.AGREE)


def test_a_new_team_waits_until_the_old_holder_lets_go(solo: Any) -> None:
    """Reproduces item 4's double: a task moved to another robot while its holder, alive but
    out of touch, never got the award that told it to stop; the new holder started at once
    and two robots executed it. Now the execute signal leaves that task out (the old holder
    neither acknowledged nor is known dead) and another process follows."""
    r1 = solo(mission("ch8_centralized"), "R1")
    arm = {"T3": 0.9, "T4": 0.9}
    team = Team(r1, {"R2": {"T1": 0.5}, "R3": {"T1": 0.9}, "R4": arm, "R5": arm,
                     "R6": arm})
    r1.run(3.0)
    assert team.holding["R3"] == "T1"
    team.rates["R3"] = {"T1": 0.0, "T2": 0.0}          # Robot 3 now bids nothing for it
    team.rates["R2"] = {"T1": 0.95, "T2": 0.0}
    team.deaf.add("R3")                                  # and hears no award
    r1.run(12.0)
    second = r1.kinds("allocation")[1]
    assert second["assignments"]["T1"] == ["R2"]
    (held,) = r1.kinds("execute_withheld")
    assert held["tasks"] == ["T1"] and held["holders"] == {"T1": ["R3"]}
    sent = [(rid, c) for rid, c in team.executes if c["process"] == second["process"]]
    assert {rid for rid, _ in sent} == {"R4", "R5", "R6"}       # nobody told to start T1
    assert all(c["tasks"] == ["T2", "T3", "T4"] and not c["unanimous"] for _, c in sent)
    later = [e for e in r1.kinds("announcement") if e["t"] > second["t"]]
    assert later and later[0]["reasons"] == ["missing bids: allocate again"]


def test_a_robot_whose_requests_all_went_unanswered_asks_again_while_a_task_is_unheld(
        tmp_path: Any) -> None:
    """Robot 2 of Chapter 8's centralized team alone, its controller R1 silent (every request
    lost, as at 50% loss all five tries of a request can be, with the completion that released
    the task): it gives the request up after five tries (need_abandoned), then asks again, its
    task list with it, while a released task has no holder it knows of. Before, it never did,
    and a task whose release the controller missed waited for ever."""
    from bnmrta.agents.settings import Settings
    from bnmrta.io.tables_file import mission_tables
    from bnmrta.mission.node import assemble_robot
    from bnmrta.runtime.sim import SimRuntime
    from bnmrta.world.sim import World

    m = mission("ch8_centralized")
    rt = SimRuntime(m.network, seed=0)
    needs: list[tuple[float, dict[str, Any]]] = []
    rt.subscribe("R1/exchange", NEED, lambda msg: needs.append((rt.now(), dict(msg.content))))
    events: list[tuple[str, dict[str, Any]]] = []
    robot = assemble_robot(m, "R2", rt, World(m, rt, 0).hardware("R2"),
                           lambda kind, data: events.append((kind, data)),
                           kb_path=tmp_path / "R2.sqlite",
                           settings=Settings.from_mission(m, mission_tables(m)))
    robot.node.start()
    # a task it completed makes it ask for a process (as its task-list agent does)
    rt.call_later(1.0, lambda: rt.publish(Message(
        Performative.INFORM, "R2/task_list", "local/mrta/trigger",
        {"reason": "task completion", "originated": True}, receiver="R2/selection")))
    rt.run(until=40.0)
    s = robot.settings
    abandoned = [d["t"] for k, d in events if k == "need_abandoned"]
    assert abandoned, (needs, [k for k, _ in events])
    first = [t for t, c in needs if t <= abandoned[0]]
    again = [(t, c) for t, c in needs if t > abandoned[0]]
    assert len(first) >= s.need_retries
    assert again and again[0][1]["reason"] == "unallocated task"
    assert again[0][0] == pytest.approx(abandoned[0] + s.need_timeout * s.need_retries, abs=0.1)
    assert again[0][1]["statuses"]["T1"][0] == "released"       # its task list goes along


def _add_task(r1: Any, tid: str) -> None:
    """An operator's request adding task `tid`, as the console's sender publishes it."""
    req = {"op": "add_task", "id": f"add-{tid}",
           "task": {"id": tid, "skills": ["driving"], "target": [5.0, 5.0]}}
    r1.tell(OPS_REQUEST, {"request": req, "issued": r1.rt.now(),
                          "reply_to": "operator/console"},
            sender="operator/console", performative=Performative.REQUEST, to_all=True)


def test_an_operators_request_starts_its_process_without_the_settle(solo: Any) -> None:
    """Issue 12: an operator's request is one deliberate event, so its MRTA process starts
    when the auctioneer takes it in (`request_settle`, 0 by default), while other triggers wait
    the 0.05 s `settle` that lets triggers close together share a process. A request arriving
    during another trigger's settle brings that start forward and shares its process."""
    m = mission("ch8_centralized")
    for settle, expect in ((0.0, 0.0), (0.05, 0.05)):
        r1 = solo(m, "R1", request_settle=settle)
        r1.run(30.0)
        before = len(r1.kinds("announcement"))
        r1.rt.call_later(0.0, lambda r1=r1: _add_task(r1, "T9"))
        r1.run(31.0)
        got = r1.kinds("request_received", request="add-T9")
        ann = r1.kinds("announcement")[before:]
        assert [e["status"] for e in got] == ["applied"]
        assert ann and "T9" in ann[0]["tasks"]
        assert ann[0]["t"] - got[0]["t"] == pytest.approx(expect, abs=1e-9)

    r1 = solo(m, "R1")
    r1.run(30.0)
    before = len(r1.kinds("announcement"))
    r1.rt.call_later(0.0, lambda: r1.tell(NEED, {"reason": "task failure", "origin": "R2"},
                                          sender="R2/exchange",
                                          performative=Performative.REQUEST))
    r1.rt.call_later(0.02, lambda: _add_task(r1, "T8"))
    r1.run(31.0)
    got = r1.kinds("request_received", request="add-T8")
    ann = r1.kinds("announcement")[before:]
    # the failure reached R1 at 30.005 (the network's 5 ms): alone it would start at 30.055
    assert ann[0]["t"] == pytest.approx(got[0]["t"], abs=1e-9) == pytest.approx(30.025)
    assert "task failure" in ann[0]["reasons"] and "T8" in ann[0]["tasks"]
