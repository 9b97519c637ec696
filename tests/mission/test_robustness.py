"""Whole missions under message loss, crashed agents and crashed robots: the invariants hold."""

from __future__ import annotations

import pytest

from bnmrta.core.domain import NetworkSpec
from bnmrta.mission import MissionResult, run_mission

from .conftest import mission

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
