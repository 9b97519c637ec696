"""The planning and coordination agents under retried, duplicated and replayed messages
(issue 13, item 1): a copy of a message already acted on changes nothing."""

from __future__ import annotations

from typing import Any

from bnmrta.agents.decision import point_ahead
from bnmrta.core.domain import Box, MapSpec, Mission
from bnmrta.mission import run_mission
from bnmrta.runtime.base import Performative
from bnmrta.topics import AWARD, COOP, EXECUTE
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
