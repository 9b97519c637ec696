"""Claims before a start (issue 13, item 4): a robot told to start a task of an award not
every robot acknowledged first claims it; one holding it under a better award objects, one
under a worse award lets it go, one that knows it is done or carries its target objects."""

from __future__ import annotations

from typing import Any

import pytest

from bnmrta.runtime.base import Message, Performative
from bnmrta.topics import AWARD, CLAIM, EXECUTE
from tests.mission.conftest import mission

from .conftest import award


def _start(solo: Any, process: str, task: str, unanimous: bool) -> None:
    solo.tell(AWARD, award(process, {task: [solo.rid]}), performative=Performative.ACCEPT)
    solo.run(solo.rt.now() + 0.2)
    solo.tell(EXECUTE, {"process": process, "reply_to": "R1/task_allocation",
                        "tasks": [task], "unanimous": unanimous},
              performative=Performative.REQUEST)


def _claims(solo: Any, **match: Any) -> list[Message]:
    """The claims `solo` sent (a broadcast once, though every other robot's node got it)."""
    out = {m.msg_id: m for m in solo.sent if m.topic == CLAIM
           and all(m.content.get(k) == v for k, v in match.items())}
    return list(out.values())


def test_a_unanimous_award_starts_at_once_another_after_its_claims(solo: Any) -> None:
    r3 = solo(mission("ch8_centralized"), "R3")
    _start(r3, "1:R1", "T1", unanimous=True)
    r3.run(0.5)
    assert [e["t"] for e in r3.kinds("task_started")] == [pytest.approx(0.205)]
    assert _claims(r3) == []
    r4 = solo(mission("ch8_centralized"), "R4")
    _start(r4, "1:R1", "T3", unanimous=False)
    r4.run(1.5)
    assert r4.kinds("task_started") == []
    r4.run(3.0)
    tries = r4.node.ctx.settings.claim_tries
    assert len(_claims(r4, task="T3", robot="R4", key=[1, 0])) == tries
    (started,) = r4.kinds("task_started")
    assert started["t"] == pytest.approx(0.205 + tries * r4.node.ctx.settings.ack_timeout)


def test_a_claim_loses_to_a_holder_under_a_better_award(solo: Any) -> None:
    """Robot 3 is told by an auctioneer of round 1 to start Task 1, which Robot 2 holds under
    a round-2 award that Robot 3 never received (two auctioneers for a while, under loss):
    Robot 2 objects and Robot 3 does not start."""
    r3 = solo(mission("ch8_centralized"), "R3")
    _start(r3, "1:R1", "T1", unanimous=False)
    r3.run(0.5)
    r3.tell(CLAIM, {"task": "T1", "key": [2, -1], "robot": "R2", "object": True},
            sender="R2/claims")
    r3.run(4.0)
    assert r3.kinds("task_started") == []
    assert [e["to"] for e in r3.kinds("claim_lost")] == ["R2"]
    assert r3.kb.robot_record("R3").task is None
    assert any(m.content.get("reason") == "task held by another robot" for m in r3.sent
               if m.topic == "mrta/need")


def test_a_holder_under_a_worse_award_lets_go_and_a_better_one_objects(solo: Any) -> None:
    r3 = solo(mission("ch8_centralized"), "R3")
    _start(r3, "3:R1", "T1", unanimous=True)
    r3.run(1.0)
    r3.tell(CLAIM, {"task": "T1", "key": [2, 0], "robot": "R2"}, sender="R2/claims")
    r3.run(1.2)
    assert len(_claims(r3, task="T1", object=True, key=[3, 0])) == 3       # it objects
    assert r3.kinds("task_abandoned") == []
    r3.tell(CLAIM, {"task": "T1", "key": [4, 0], "robot": "R2"}, sender="R2/claims")
    r3.run(1.4)
    (gone,) = r3.kinds("task_abandoned")
    assert gone["task"] == "T1" and "R2" in gone["reason"]
    assert [e["to"] for e in r3.kinds("task_yielded")] == ["R2"]
    assert r3.kb.robot_record("R3").task is None


def test_a_claim_on_a_task_known_done_is_objected_to(solo: Any) -> None:
    """Item 4's other double: the old holder finished the task, the auctioneer did not know
    and gave it to another robot, which would have done it a second time."""
    r3 = solo(mission("ch8_centralized"), "R3")
    _start(r3, "1:R1", "T1", unanimous=True)
    r3.run(9.0)
    assert r3.kinds("task_completed", task="T1")
    r3.tell(CLAIM, {"task": "T1", "key": [5, 0], "robot": "R2"}, sender="R2/claims")
    r3.run(9.2)
    (obj, *_) = _claims(r3, task="T1", object=True)
    assert obj.content["done"] == ["completed", None] and obj.receiver == "R2"
    r2 = solo(mission("ch8_centralized"), "R2")
    _start(r2, "5:R1", "T1", unanimous=False)
    r2.run(0.5)
    r2.tell(CLAIM, dict(obj.content), sender="R3/claims")
    r2.run(4.0)
    assert r2.kinds("task_started") == []
    assert r2.kb.task_state("T1")[0] == "completed"
