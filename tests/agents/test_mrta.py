"""Auctioneer selection under late copies of old announcements (issue 13, item 1)."""

from __future__ import annotations

from typing import Any

from bnmrta.runtime.base import Performative
from bnmrta.topics import ANNOUNCE, CFP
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
