"""One robot's real node on the simulated runtime and world, the test speaking for the rest of
the team (its auctioneer, its team mates) with messages on the network."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bnmrta.agents.framework import RobotNode
from bnmrta.agents.settings import Settings
from bnmrta.core.domain import Mission
from bnmrta.io.tables_file import mission_tables
from bnmrta.kb import KnowledgeBase
from bnmrta.mission.node import assemble_robot
from bnmrta.runtime.base import Message, Performative
from bnmrta.runtime.sim import SimRuntime
from bnmrta.topics import ACK, AWARD, BID, CLAIM, COOP, EXECUTE, NEED, POSE
from bnmrta.world.sim import World


class Solo:
    """Robot `rid` of `mission`, started at t=0; every message it sends is in `sent`."""

    def __init__(self, mission: Mission, rid: str, folder: Path, **settings: float) -> None:
        self.rid = rid
        self.rt = SimRuntime(mission.network, seed=0)
        self.world = World(mission, self.rt, np.random.default_rng(0))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cfg = Settings.from_mission(mission, mission_tables(mission), **settings)
        self.events: list[dict[str, Any]] = []
        robot = assemble_robot(mission, rid, self.rt, self.world.hardware(rid),
                               lambda k, d: self.events.append({"kind": k, **d}),
                               kb_path=folder / f"{rid}.sqlite", settings=cfg,
                               durable=False)
        self.node: RobotNode = robot.node
        self.kb: KnowledgeBase = robot.kb
        self.sent: list[Message] = []
        for other in (r.id for r in mission.robots if r.id != rid):
            for topic in (ACK, BID):        # answers go to the auctioneer's endpoint
                self.rt.subscribe(f"{other}/task_allocation", topic, self.sent.append)
            for topic in (NEED, COOP, POSE, CLAIM, EXECUTE, AWARD):
                self.rt.subscribe(f"{other}/test", topic, self.sent.append)
        self.node.start()

    def tell(self, topic: str, content: dict[str, Any], *, sender: str = "R1/task_allocation",
             performative: Performative = Performative.INFORM, to_all: bool = False) -> None:
        """A message from another robot of the team to this one (or to everyone)."""
        self.rt.publish(Message(performative, sender, topic, content,
                                None if to_all else self.rid))

    def run(self, until: float) -> None:
        self.rt.run(until=until)

    def kinds(self, kind: str, **match: Any) -> list[dict[str, Any]]:
        return [e for e in self.events if e["kind"] == kind
                and all(e.get(k) == v for k, v in match.items())]

    def close(self) -> None:
        self.node.stop()
        self.kb.close()


@pytest.fixture
def solo(tmp_path: Path) -> Iterator[Any]:
    made: list[Solo] = []

    def make(mission: Mission, rid: str, **settings: float) -> Solo:
        s = Solo(mission, rid, tmp_path, **settings)
        made.append(s)
        return s
    yield make
    for s in made:
        s.close()


def award(process: str, assignments: dict[str, list[str]], *, auctioneer: str = "R1",
          bidders: list[str] | None = None) -> dict[str, Any]:
    """An award's content, as the auctioneer `auctioneer` sends it."""
    rnd = int(process.split(":")[0])
    return {"process": process, "round": rnd, "auctioneer": auctioneer,
            "assignments": assignments,
            "bidders": bidders or sorted({r for rs in assignments.values() for r in rs}),
            "reply_to": f"{auctioneer}/task_allocation"}
