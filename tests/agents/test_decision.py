"""The planning and coordination agents under retried, duplicated and replayed messages
(issue 13, item 1): a copy of a message already acted on changes nothing."""

from __future__ import annotations

from typing import Any

import numpy as np

from bnmrta.agents.decision import ReallocationAgent, point_ahead, rate_memo
from bnmrta.agents.framework import RobotContext
from bnmrta.agents.knowledge import own_rates
from bnmrta.agents.settings import Settings
from bnmrta.agents.setups import seed_kb
from bnmrta.core.domain import Box, MapSpec, Mission, Robot, Task
from bnmrta.core.tables import battery_bin_of, expert_tables
from bnmrta.kb import KnowledgeBase
from bnmrta.mission import run_mission
from bnmrta.runtime.base import Performative
from bnmrta.runtime.sim import SimRuntime
from bnmrta.topics import AWARD, COOP, EXECUTE
from bnmrta.world.travel import GridCache
from tests.mission.conftest import mission

from .conftest import award


def _execute(solo: Any, process: str) -> None:
    solo.tell(EXECUTE, {"process": process, "reply_to": "R1/task_allocation"},
              performative=Performative.REQUEST)


def test_a_replayed_execute_does_not_restart_a_failed_task(solo: Any) -> None:
    """Robot 3 cannot reach Task 1 (walls all around its point) and gives it up; a copy of
    the execute signal arriving afterwards used to start it again, without any award."""
    m = mission("ch8_centralized")
    walls = (((17, 17), (23, 18)), ((17, 22), (23, 23)), ((17, 18), (18, 22)),
             ((22, 18), (23, 22)))
    m = m.model_copy(update={"map": MapSpec(bounds=m.map.bounds if m.map else
                                            ((-30, -30), (30, 30)),
                                            obstacles=tuple(Box(min=a, max=b)
                                                            for a, b in walls))})
    r3 = solo(m, "R3")
    r3.tell(AWARD, award("1:R1", {"T1": ["R3"]}), performative=Performative.ACCEPT)
    r3.run(0.5)
    _execute(r3, "1:R1")
    r3.run(2.0)
    assert len(r3.kinds("task_started", task="T1")) == 1
    assert [e["reason"][:7] for e in r3.kinds("task_failed", task="T1")] == ["no path"]
    _execute(r3, "1:R1")          # the copy
    r3.run(4.0)
    assert len(r3.kinds("task_started", task="T1")) == 1
    assert len(r3.kinds("task_failed", task="T1")) == 1


def _arm_team(solo: Any) -> Any:
    """Robot 5 on Task 4 with Robot 4 (the test): awarded, executing, arrived, done."""
    r5 = solo(mission("ch8_centralized"), "R5")
    r5.tell(AWARD, award("1:R1", {"T4": ["R4", "R5"]}), performative=Performative.ACCEPT)
    r5.run(0.5)
    _execute(r5, "1:R1")
    r5.run(10.0)
    assert any(m.topic == COOP and m.receiver == "R4" for m in r5.sent)   # R5 arrived
    r5.tell(COOP, {"task": "T4", "robot": "R4"}, sender="R4/coordination")
    r5.run(11.0)
    assert len(r5.kinds("robot_done", task="T4")) == 1
    return r5


def test_a_finished_member_answers_an_arrival_but_never_an_answer(solo: Any) -> None:
    """Reproduces item 1's storm: two finished members of a two-robot task answered each
    other's arrival messages forever (Chapter 9's mission with duplicated messages froze)."""
    r5 = _arm_team(solo)

    def answers() -> list[dict[str, Any]]:
        return [m.content for m in r5.sent if m.topic == COOP and m.content.get("answer")]
    assert answers() == []
    r5.tell(COOP, {"task": "T4", "robot": "R4", "answer": True}, sender="R4/coordination")
    r5.run(12.0)
    assert answers() == []         # an answer is not answered
    r5.tell(COOP, {"task": "T4", "robot": "R4"}, sender="R4/coordination")
    r5.run(13.0)
    assert answers() == [{"task": "T4", "robot": "R5", "answer": True}]   # a late arrival is


def test_an_award_of_a_part_already_done_is_not_done_again(solo: Any) -> None:
    """Robot 5 has done its part of Task 4, which waits for Robot 4 to declare it; a later
    process awards Task 4 to both again. Robot 5 used to drive there and finish again: a
    second success attempt of one part in the training records."""
    r5 = _arm_team(solo)
    r5.tell(AWARD, award("2:R1", {"T4": ["R4", "R5"]}), performative=Performative.ACCEPT)
    r5.run(11.5)
    _execute(r5, "2:R1")
    r5.run(14.0)
    assert len(r5.kinds("task_started", task="T4")) == 1
    assert len(r5.kinds("robot_done", task="T4")) == 1
    assert [a["task"] for a in r5.kb.attempts()] == ["T4"]
    assert r5.kb.robot_record("R5").task is None


def test_a_bump_marks_the_step_the_robot_was_taking_not_the_path_s_start() -> None:
    """Item 3's phantom: blocked at (17.5, 17.5) on its way from (10, 10) to (20, 20), Robot 3
    (no range sensor) marked a cell around (10, 10), behind it, where it had set off."""
    path = [(10.0 + k, 10.0 + k) for k in range(11)]
    assert point_ahead(path, (17.5, 17.5)) == (18.0, 18.0)
    assert point_ahead(path, (17.0, 17.0)) == (18.0, 18.0)      # on a waypoint: the next
    assert point_ahead(path, (10.0, 10.0)) == (11.0, 11.0)
    assert point_ahead(path, (20.0, 20.0)) is None
    bent = [(0.0, 0.0), (0.0, 5.0), (5.0, 5.0)]
    assert point_ahead(bent, (2.0, 5.0)) == (5.0, 5.0)


def test_a_bump_on_a_diagonal_step_leaves_the_cell_ahead_free() -> None:
    """A robot without a range sensor steps diagonally from (5, -11) to its task's point
    (6, -12) and is stopped by the corner of an unknown box that ends 0.3 m short of the point
    (found by the chaos campaign). It marks the two cells beside the step, not the point,
    goes round and does the task; marking the point made the task impossible."""
    m = Mission.model_validate({
        "cpts": "expert", "threshold": 0.0,
        "map": {"bounds": [[-15, -20], [15, 5]], "resolution": 1.0,
                "obstacles": [{"min": [5.3, -11.7], "max": [10.1, -8.0], "known": False}]},
        "robots": [{"id": "R1", "skills": ["driving", "camera"], "battery": 4.5,
                    "position": [4, -10]}],
        "tasks": [{"id": "T1", "skills": ["driving", "camera"], "target": [6, -12]}],
        "world": {"time_limit": 120}})
    r = run_mission(m)
    blocked = [e for e in r.events if e["kind"] == "blocked"]
    assert blocked and (blocked[0]["x"], blocked[0]["y"]) == (5.0, -11.0)
    assert r.success and list(r.completed) == ["T1"], r.verdict


def test_a_recheck_computes_again_only_when_what_the_rate_depends_on_changed() -> None:
    """The re-allocation check's rate for the held task through 300 random changes of the
    robot's state (pose, battery inside and across bins, conditions, failure, map, service):
    always the rate `own_rates` computes from scratch, bit for bit; computed again exactly
    when one of those changed (a battery drain inside its bin is no change)."""
    m = Mission(robots=[Robot(id="R1", skills=("driving", "camera"), battery=3.6,
                              position=(1.0, 1.0))],
                tasks=[Task(id="T1", skills=("driving", "camera"), target=(8.0, 8.0))],
                map=MapSpec(bounds=((0.0, 0.0), (10.0, 10.0))))
    tables = expert_tables()
    rng = np.random.default_rng(51)
    with KnowledgeBase(robot_id="R1", durable=False) as kb:
        seed_kb(kb, m, "R1")
        kb.update_robot("R1", task="T1", set_task=True)
        ctx = RobotContext("R1", SimRuntime(), kb, Settings.from_mission(m, tables), None,
                           shared={"grids": GridCache(m)})
        agent = ReallocationAgent(ctx)
        agent.start()
        memo = rate_memo(agent)
        computed = 0
        for k in range(300):
            change = rng.integers(0, 8)
            rec = kb.robot_record("R1")
            same = False
            if change == 0:
                kb.update_robot("R1", position=(float(rng.uniform(0, 10)),
                                                float(rng.uniform(0, 10))))
            elif change == 1:
                new = float(np.clip(rec.battery - rng.uniform(0, 0.2), 2.05, 4.95))
                same = battery_bin_of(new) == battery_bin_of(rec.battery)
                kb.update_robot("R1", battery=new)
            elif change == 2:
                kb.update_robot("R1", conditions={"camera": float(rng.choice([0.3, 0.9]))})
                same = rec.conditions == kb.robot_record("R1").conditions
            elif change == 3:
                kb.update_robot("R1", failed=bool(rng.random() < 0.3))
                same = rec.failed == kb.robot_record("R1").failed
            elif change == 4:
                x = float(rng.uniform(0, 9))
                same = not kb.add_obstacles([Box(min=(x, 3.0), max=(x + 1.0, 5.0))], "R1", k)
            elif change == 5:
                kb.update_robot("R1", out_of_service=bool(rng.random() < 0.3))
                same = rec.out_of_service == kb.robot_record("R1").out_of_service
            else:
                kb.update_robot("R1", seen_at=float(k))      # no change the rate sees
                same = True
            before = memo.hits + memo.misses
            rate = agent._held_rate(kb.task("T1"))
            did = memo.hits + memo.misses > before
            computed += did
            assert did == (not same or k == 0)
            fresh = own_rates(kb, "R1", [kb.task("T1")], m, tables, GridCache(m))[1]
            assert rate.hex() == float(fresh[0]).hex()
        assert 50 < computed < 300
