"""The exchange agent under retried and replayed awards (issue 13, item 1)."""

from __future__ import annotations

from typing import Any

from bnmrta.runtime.base import Performative
from bnmrta.topics import ACK, AWARD, EXECUTE
from tests.mission.conftest import mission

from .conftest import award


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
