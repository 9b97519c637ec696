"""Assembling one robot's computer from a mission: its knowledge base, settings and agents.

`assemble_robot` is the one place a robot node is built, for the simulated runner
(`bnmrta.mission.simulate`) and for a live robot process (`bnmrta.mission.robot_process`)
alike, so the agents run unchanged in both: open (or rejoin) the knowledge base, seed it from
the mission, resolve the mission-wide settings, share the grid cache, make the context and add
the robot's agents for its set-up.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bnmrta.agents.framework import EventSink, RobotContext, RobotNode
from bnmrta.agents.settings import Settings
from bnmrta.agents.setups import build_node, seed_kb
from bnmrta.core.domain import Mission
from bnmrta.errors import InputError
from bnmrta.kb import MEMORY, KnowledgeBase
from bnmrta.runtime.base import Runtime
from bnmrta.world.hardware import Hardware
from bnmrta.world.travel import GridCache


@dataclass
class AssembledRobot:
    """A robot's node with its knowledge base; `rejoined` when the KB was this mission's."""

    node: RobotNode
    kb: KnowledgeBase
    rejoined: bool

    @property
    def settings(self) -> Settings:
        return self.node.ctx.settings


def remove_kb(path: Path) -> None:
    """Delete a knowledge base file with its WAL and shared-memory files."""
    for suffix in ("", "-wal", "-shm"):
        Path(str(path) + suffix).unlink(missing_ok=True)


def open_kb(mission: Mission, robot_id: str, path: Path, *, fresh: bool,
            durable: bool = True) -> tuple[KnowledgeBase, bool]:
    """The robot's KB at `path` and whether it rejoins from it: a KB left by this mission is
    kept (a restarted robot process carries on from what it knew) unless `fresh`; one of
    another mission is refused; a new one is seeded from the mission."""
    memory = str(path) == MEMORY        # a campaign's runs: nothing on disk to find or remove
    if fresh and not memory:
        remove_kb(path)
    existed = not memory and path.exists()
    kb = KnowledgeBase(path, robot_id, durable=durable)
    owner = kb.get_meta("mission")
    if existed and owner not in (None, mission.name):
        kb.close()
        raise InputError(str(path), None,
                         f"knowledge base of mission {owner!r}, not {mission.name!r}")
    rejoined = existed and owner == mission.name
    if rejoined:
        kb.set_meta("restarted", True)      # the planner gives its old task back (see there)
    else:
        seed_kb(kb, mission, robot_id)
    return kb, rejoined


def assemble_robot(mission: Mission, robot_id: str, runtime: Runtime, hardware: Hardware,
                   emit: EventSink, *, kb_path: Path, settings: Settings,
                   grids: GridCache | None = None, fresh: bool = True,
                   durable: bool = True) -> AssembledRobot:
    """Build robot `robot_id`'s node (not started): KB, context, the agents of its set-up.

    `settings` are the mission-wide settings (one object for a whole simulated team);
    `grids` may be shared by every robot of one process (it is only a cache)."""
    kb, rejoined = open_kb(mission, robot_id, kb_path, fresh=fresh, durable=durable)
    shared: dict[str, Any] = {"grids": grids if grids is not None else GridCache(mission)}
    ctx = RobotContext(robot_id, runtime, kb, settings, hardware, emit, shared)
    return AssembledRobot(node=build_node(ctx), kb=kb, rejoined=rejoined)
