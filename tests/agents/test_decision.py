"""The planning and coordination agents under retried, duplicated and replayed messages
(issue 13, item 1): a copy of a message already acted on changes nothing."""

from __future__ import annotations

from typing import Any

from bnmrta.runtime.base import Performative
from bnmrta.topics import AWARD, COOP, EXECUTE
from tests.mission.conftest import mission

from .conftest import award


def _execute(solo: Any, process: str) -> None:
    solo.tell(EXECUTE, {"process": process, "reply_to": "R1/task_allocation"},
              performative=Performative.REQUEST)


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
