"""Whole missions under message loss, crashed agents and crashed robots: the invariants hold."""

from __future__ import annotations

from collections import Counter

import pytest

from bnmrta.core.domain import Box, Fault, Mission, NetworkSpec
from bnmrta.mission import MissionResult, run_mission, simulate
from bnmrta.runtime.base import Message, node_of
from bnmrta.runtime.sim import SimRuntime

from .conftest import MISSIONS, mission

LOSSY = NetworkSpec(delay=0.01, jitter=0.03, drop=0.2, duplicate=0.1)


def assert_invariants(r: MissionResult) -> None:
    assert r.violations == []
    assert r.success, r.verdict
    assert set(r.completed) == {t.id for t in r.mission.tasks}
    assert all(len(ts) == 1 for ts in r.completed.values()), r.completed
    for p in r.processes:
        robots = [x for rs in p.assignments.values() for x in rs]
        assert len(robots) == len(set(robots))                      # Rule I
        for t, rs in p.assignments.items():
            assert len(rs) == r.mission.task(t).robots.count        # Rule II


@pytest.mark.parametrize("name", ["ch8_distributed", "ch8_centralized", "ch8_decentralized"])
@pytest.mark.parametrize("seed", [0, 3])
def test_lossy_duplicating_network(name: str, seed: int) -> None:
    m = mission(name).model_copy(update={"network": LOSSY})
    r = run_mission(m, seed=seed)
    assert r.network["dropped"] > 50 and r.network["duplicated"] > 20
    assert_invariants(r)


def test_backups_take_over_crashed_planning_auctioneer_and_exchange_agents() -> None:
    r = run_mission(mission("ch8_distributed"),
                    kills=[(2.0, "R3", "planning"), (3.9, "R1", "task_allocation"),
                           (5.0, "R4", "exchange")])
    assert_invariants(r)
    takeovers = [(e["robot"], e["of"]) for e in r.events if e["kind"] == "takeover"]
    assert takeovers == [("R3", "planning"), ("R1", "task_allocation"), ("R4", "exchange")]
    # the new planning agent resumed Task 1 where the old one stopped
    assert [e["robot"] for e in r.events if e["kind"] == "task_completed" and
            e["task"] == "T1"] == ["R3"]
    # the new auctioneer ran the Task 2/4 process the dead one missed
    assert any("resumed after takeover" in p.reasons for p in r.processes)


def test_distributed_auctioneer_is_re_elected_when_its_robot_dies() -> None:
    r = run_mission(mission("ch8_distributed"), crashes=[(1.0, "R1")])
    assert_invariants(r)
    elected = [(e["robot"], e["term"]) for e in r.events if e["kind"] == "auctioneer_elected"]
    assert elected == [("R2", 1)]
    later = [p for p in r.processes if p.t > 1.0]
    assert later and {p.auctioneer for p in later} == {"R2"}
    assert all("R1" not in rs for p in later for rs in p.assignments.values())


def test_a_dead_robot_s_task_is_offered_again() -> None:
    r = run_mission(mission("ch8_distributed"), crashes=[(2.0, "R6")])
    assert_invariants(r)
    t3 = [p.assignments["T3"] for p in r.processes if "T3" in p.new_assignments()]
    assert t3[0] == ("R6",) and t3[-1] != ("R6",)
    assert any(e["kind"] == "robots_silent" and e["robots"] == ["R6"] for e in r.events)


@pytest.mark.parametrize("name,seed", [("ch9_search_and_rescue", 2), ("ch8_abnormal", 3),
                                       ("ch9_unknown_obstacle", 1)])
def test_lossy_network_in_the_search_and_rescue_and_abnormal_runs(name: str, seed: int) -> None:
    """Seeds that once split the auctioneer's view (a new auctioneer missing a holder's bid) or
    left a two-robot task waiting on a lost bid."""
    m = mission(name).model_copy(update={"network": LOSSY})
    r = run_mission(m, seed=seed)
    assert r.violations == [] and r.success, r.verdict
    assert set(r.completed) == set(r.released)
    assert all(len(ts) == 1 for ts in r.completed.values())
    assert r.end_time < 100.0


class ReplayingRuntime(SimRuntime):
    """A simulated network that delivers every message between robots twice: the copy
    `LAG` seconds later under a new message id, as a sender's retransmission or a replay the
    receivers cannot tell from a new message."""

    LAG = 0.3

    def publish(self, msg: Message) -> None:
        super().publish(msg)
        if not msg.topic.startswith("local/") and (
                msg.receiver is None or node_of(msg.receiver) != node_of(msg.sender)):
            self.call_later(self.LAG, lambda: SimRuntime.publish(self, msg))


@pytest.mark.parametrize("name", sorted(p.stem for p in MISSIONS.glob("*.yaml")))
def test_every_handler_is_idempotent_under_replayed_messages(
        name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Reproduces a replay bug of item 1: in the decentralized mission a replayed trigger
    started a process that re-awarded Task 5 to Robot 6, whose part of it was done, and Robot 6
    did it again (a second success attempt in the training records)."""
    monkeypatch.setattr(simulate, "SimRuntime", ReplayingRuntime)
    r = run_mission(mission(name))
    assert r.success and r.violations == [], r.verdict
    done = Counter((e["robot"], e["task"]) for e in r.events if e["kind"] == "robot_done")
    assert [k for k, n in done.items() if n > 1] == []
    wins = Counter((a["robot"], a["task"]) for a in r.attempts if a["success"])
    assert [k for k, n in wins.items() if n > 1] == []


@pytest.mark.parametrize("name", ["ch8_distributed", "ch8_centralized", "ch8_decentralized",
                                  "ch9_search_and_rescue"])
def test_every_message_twice_changes_nothing(name: str) -> None:
    """With every message between robots duplicated (no jitter: the copy arrives right after
    the original), the run is the clean run: same allocations, same executions."""
    m = mission(name)
    clean = run_mission(m)
    twice = run_mission(m.model_copy(update={"network": m.network.model_copy(
        update={"duplicate": 1.0})}))
    assert twice.network["duplicated"] == twice.network["sent"] - twice.network["dropped"]
    assert twice.allocation_sequence() == clean.allocation_sequence()

    def executed(r: MissionResult) -> list[tuple[str, str, str, float]]:
        return [(e["kind"], e["robot"], e["task"], round(e["t"], 9)) for e in r.events
                if e["kind"] in ("task_started", "robot_done", "task_completed")]
    assert executed(twice) == executed(clean)


def test_the_auctioneer_s_own_task_is_offered_again_when_its_computer_dies() -> None:
    """Reproduces item 2: Robot 1, the elected auctioneer, holds Task 2 when its computer dies
    at 5 s. The mission stalled at 313 s with Tasks 2, 5 and 6 never done: the new auctioneer
    had never heard from Robot 1 (an auctioneer's poses went to itself) and a robot counted as
    silent only once it had been heard from."""
    m = mission("ch8_distributed").model_copy(update={"faults": (
        Fault(at=5.0, kind="crash", robot="R1"),)})
    r = run_mission(m)
    assert_invariants(r)
    t2 = [(p.t, p.auctioneer, p.assignments["T2"]) for p in r.processes
          if "T2" in p.new_assignments()]
    assert t2[0][1:] == ("R1", ("R1",))
    assert t2[-1][1] == "R2" and t2[-1][2] != ("R1",)
    silent = next(e for e in r.events if e["kind"] == "robots_silent")
    elected = next(e for e in r.events if e["kind"] == "auctioneer_elected")
    assert silent["robot"] == "R2" and silent["robots"] == ["R1"]
    # counted from the election: no pose of Robot 1 ever reached Robot 2
    assert silent["t"] - elected["t"] == pytest.approx(7.0, abs=2.1)


HEAVY = NetworkSpec(drop=0.5, duplicate=0.2, jitter=0.3)


@pytest.mark.parametrize("name,seed", [("ch8_centralized", 3), ("ch8_distributed", 1),
                                       ("ch8_distributed", 4), ("ch8_decentralized", 3),
                                       ("ch8_abnormal", 3), ("ch9_failing_robot", 5)])
def test_no_task_is_over_staffed_under_heavy_loss(name: str, seed: int) -> None:
    """Reproduces item 5 of the issue: with half the messages lost, a fifth duplicated and
    0.3 s of jitter, each of these runs had two robots on one task (a working robot judged
    silent and its task re-awarded; two auctioneers at once; a robot on two kept tasks):
    the invariant check caught it, the protocol produced it."""
    m = mission(name).model_copy(update={"network": HEAVY})
    r = run_mission(m, seed=seed)
    assert r.violations == []
    assert r.success, r.verdict
    assert all(len(ts) == 1 for ts in r.completed.values())
    assert r.network["dropped"] > 0.4 * r.network["sent"]


def test_the_bid_window_grows_while_bids_arrive_late() -> None:
    """Found by the chaos sweep: with 0.2-0.7 s per hop, a decentralized team's bids (CFP to
    the leaders, to the members, and back: four hops) always came after the auctioneer's 1 s
    window, so Tasks 3 and 4 were never allocated (time limit, every seed 6-15). Late bids now
    double the window, up to five bid timeouts."""
    m = mission("ch8_decentralized")
    m = m.model_copy(update={"network": NetworkSpec(delay=0.2, jitter=0.5)})
    r = run_mission(m, seed=6)
    assert r.success and r.violations == [], r.verdict
    windows = [e["seconds"] for e in r.events if e["kind"] == "bid_window"]
    assert windows[0] == 2.0 and max(windows) <= 5.0
    clean = run_mission(mission("ch8_decentralized"))
    assert not any(e["kind"] == "bid_window" for e in clean.events)


@pytest.mark.parametrize("leader,successor", [("R4", "R5"), ("R1", "R2")])
def test_a_team_whose_leader_dies_elects_the_next_member(leader: str, successor: str) -> None:
    """Reproduces item 10 of the issue: in the decentralized mission, the computer of a team
    leader (Robot 4; or Robot 1, also the auctioneer) dies at 3 s. Nobody relayed to its team
    any more: the mission ran to its time limit (661 processes) with half its tasks undone.
    Now the team elects its next member (bully on the robot order within the team), which
    relays from then on and, as a leader, may be elected auctioneer."""
    m = mission("ch8_decentralized").model_copy(update={"faults": (
        Fault(at=3.0, kind="crash", robot=leader),)})
    r = run_mission(m)
    assert_invariants(r)
    (elected,) = [e for e in r.events if e["kind"] == "leader_elected"]
    assert elected["robot"] == successor and elected["term"] == 1
    assert 3.0 + 3.5 <= elected["t"] <= 3.0 + 3.5 + 1.5      # silent leader, then bully
    team = next(rs for rs in r.mission.system.teams.values() if leader in rs)
    later = [p for p in r.processes if p.t > elected["t"]]
    assert later and all(leader not in p.robots for p in later)
    assert any(set(team) - {leader} <= set(p.robots) for p in later)   # its team bids again
    if leader == "R1":
        assert later[-1].auctioneer == successor


def test_a_robot_carrying_a_target_keeps_its_task() -> None:
    """Found by the chaos suite's mission generator: in random mission 13 (decentralized, no
    fault, no loss) Robot 2 was carrying Task 1's target when a process moved Task 1 to Robot 4;
    Robot 2 went on (stopping drops the target where nobody can do the task) and its leader's
    acknowledgement released it anyway, so Robot 4 started too: two robots on Task 1, and a
    process every 0.11 s. Now the allocation gives a carry back to its carrier, and a leader's
    acknowledgement says what each member holds."""
    from bnmrta.mission.generate import random_mission

    r = run_mission(random_mission(13))
    assert r.success and r.violations == [], r.verdict
    assert not any(e["kind"] == "reassignment_refused" for e in r.events)
    assert len(r.processes) < 12


def test_a_decentralized_team_under_heavy_loss_gets_its_bids_through() -> None:
    """Found by the chaos suite: random mission 89663 (decentralized) under heavy loss with
    its first leader's computer dying at 22.5 s ran to its 900-s limit with Task 7 (two camera
    robots) never done: a bid crosses four lossy hops (CFP to the leader, to the member, and
    back), each sent once, and the heartbeats alone kept electing new leaders and auctioneers.
    Now the auctioneer announces again to those not heard from late in the window, a leader
    calls its members again, and a CFP counts as the auctioneer's (or leader's) heartbeat."""
    from bnmrta.mission.generate import random_mission

    m = random_mission(89663)
    m = m.model_copy(update={"network": HEAVY, "faults": (
        Fault(at=22.47, kind="crash", robot="R1"),),
        "world": m.world.model_copy(update={"time_limit": 900.0})})
    r = run_mission(m, seed=4243, stall_limit=150.0)
    assert r.success and r.violations == [], r.verdict
    assert r.end_time < 300.0


def _chaos_case(m: Mission, network: NetworkSpec, faults: tuple[Fault, ...]) -> Mission:
    """A case the chaos campaign found (bench/chaos.py --seed 2026), as it drew it."""
    return m.model_copy(update={"network": network, "faults": faults,
                                "world": m.world.model_copy(update={"time_limit": 900.0})})


def test_a_member_whose_part_is_done_rejoins_its_task_s_new_team() -> None:
    """Chaos run 61: Robot 4, declarer of Task 4, missed Robot 5's arrival (8% loss); Robot 5,
    done, left; a process moved Task 4 to Robots 5 and 6, and Robot 5, its part done, stayed
    away: Robot 6 waited for a declaration nobody would make (stalled, Task 4 never done). Now
    a member awarded again a task whose part it did rejoins the new team where it stands (after
    a claim: the old declarer may have declared it), without a second attempt."""
    box = Box(min=(18.4, -21.1), max=(21.7, -19.0), known=False)
    m = _chaos_case(mission("ch8_decentralized"), NetworkSpec(drop=0.0841142098212328),
                    (Fault(at=7.4, kind="obstacle", obstacle=box),))
    r = run_mission(m, seed=7121, stall_limit=150.0)
    assert r.violations == []
    assert len(r.completed["T4"]) == 1
    wins = Counter((a["robot"], a["task"]) for a in r.attempts if a["success"])
    assert max(wins.values()) == 1


def test_a_robot_whose_nearest_lattice_point_is_blocked_plans_from_a_free_corner() -> None:
    """Chaos run 93: Robot 4 stopped at (18.5, 19.5), beside a box that appeared over Task 1's
    point; its bump marked the lattice point nearest to it, and every path it planned started
    there: no path to anywhere, so Tasks 4 and 5 (two arm robots, and only two) were never
    done. Now it plans from the best free corner of its cell, as cost D measures the way."""
    from bnmrta.mission.generate import random_mission

    box = Box(min=(17.7, 19.9), max=(22.3, 24.1), known=False)
    m = _chaos_case(random_mission(27953), NetworkSpec(jitter=0.1670672796641008),
                    (Fault(at=4.02, kind="obstacle", obstacle=box),
                     Fault(at=26.2, kind="obstacle", obstacle=box)))
    r = run_mission(m, seed=325, stall_limit=150.0)
    assert r.violations == []
    assert {"T4", "T5"} <= set(r.completed)
    assert "T1" not in r.completed           # its point is inside the box


def test_team_mates_claims_do_not_cancel_each_other() -> None:
    """Chaos run 143: Robots 2 and 6, awarded Task 5 together, claimed it; a new process gave
    it to both again, one adopted the new award a moment before the other, and each took the
    other's claim for a rival's: claim lost, a new process, again every 1.3 s until the time
    limit. Team mates now ignore each other's claims, and a claim goes on when its task is
    awarded again."""
    m = _chaos_case(mission("ch8_decentralized"), NetworkSpec(duplicate=0.10417182528985514),
                    (Fault(at=6.9, kind="crash", robot="R1"),))
    r = run_mission(m, seed=8292, stall_limit=150.0)
    assert r.success and r.violations == [], r.verdict
    assert sum(1 for e in r.events if e["kind"] == "claim_lost") <= 2
    assert r.end_time < 120.0


def test_a_granted_claim_starts_under_the_award_that_gives_the_task_again() -> None:
    """Chaos run 11 (the campaign's second pass): Robot 6's claim for Task 4, made under
    process 7's award, was granted after it had adopted process 8's, which gave it Task 4 again
    but sent it no execute signal (its bid was missing from process 8); the grant named process
    7 and was ignored, and Task 4 waited for Robot 6 until the run stalled."""
    box = Box(min=(11.5, -8.4), max=(16.4, -3.8), known=False)
    m = _chaos_case(mission("ch8_centralized"),
                    NetworkSpec(jitter=0.018719878304053816, drop=0.2670114872579627,
                                duplicate=0.11495560326779468),
                    (Fault(at=4.04, kind="obstacle", obstacle=box),
                     Fault(at=8.99, kind="crash", robot="R4")))
    r = run_mission(m, seed=2627, stall_limit=150.0)
    assert r.success and r.violations == [], r.verdict
    assert [rs for rs in (p.assignments.get("T4") for p in r.processes) if rs][-1] == \
        ("R5", "R6")


def test_a_robot_taken_for_silent_and_heard_again_gets_its_task_allocated_again() -> None:
    """A generated centralized mission under heavy loss (found by the chaos campaign, seed 7
    run 261): R4 waits at T3's point for its team mate when half its poses are lost and the
    controller takes it for silent; the process that follows cannot staff T3 without it and
    leaves it unallocated. R4 is heard again soon after; before, nothing asked for another
    process and the run stalled with T3 undone. Now the controller allocates again."""
    from bnmrta.mission.generate import random_mission

    m = random_mission(42502).model_copy(update={
        "network": HEAVY, "faults": (Fault(at=22.19, kind="crash", robot="R3"),)})
    r = run_mission(m, seed=2953)
    assert any(e["kind"] == "robots_silent" and e["robots"] == ["R4"] for e in r.events)
    assert any("robot heard again: R4" in p.reasons for p in r.processes)
    assert r.violations == [] and r.success, r.verdict
