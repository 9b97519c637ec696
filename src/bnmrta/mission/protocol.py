"""What the processes of a live mission agree on, beyond the agents' own messages.

The protocol (topics in `bnmrta.topics`; every message signed, see `bnmrta.runtime.wire`):
robots report `READY` (who they see) until the world, once every robot sees the whole team,
broadcasts `START` with the mission epoch (mission time 0 a moment later, `START_LEAD`, so all
start together, as in simulation); a robot process that (re)appears later is sent the start at
once and joins the running mission. Robots send their agents' events on `EVENTS` to the world's
monitor (a robot's events of one turn of its loop in one message, `{"events": [...]}`). At the
end the world broadcasts `END`; robots answer `REPORT` (their attempts, for the training
records) and exit. Every wait is bounded.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bnmrta.core.domain import Mission
from bnmrta.runtime.base import TimerHandle
from bnmrta.runtime.live import LiveRuntime
from bnmrta.topics import WORLD_NODE

#: the world process's endpoints: mission control (ready, report) and the monitor (events)
CONTROL = f"{WORLD_NODE}/control"
MONITOR = f"{WORLD_NODE}/monitor"

#: wall seconds between the start broadcast and mission time 0
START_LEAD = 0.5


def mission_key(mission: Mission) -> str:
    """The mission's name as a zenoh key chunk (`bnmrta/<key>/...`)."""
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", mission.name) or "mission"


def robot_control(robot_id: str) -> str:
    """A robot process's own endpoint for the mission protocol."""
    return f"{robot_id}/control"


def plain(obj: Any) -> Any:
    """A JSON value for `obj` (numpy scalars and arrays, tuples, sets, paths included).

    >>> plain({"rates": np.array([0.5]), 1: (np.int64(2), {"a"}), "ok": [True, None, "x"]})
    {'rates': [0.5], '1': [2, ['a']], 'ok': [True, None, 'x']}
    """
    kind = type(obj)
    if kind is str or kind is float or kind is int or kind is bool or obj is None:
        return obj          # the leaves of nearly every event, before any isinstance
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj


class MissionClock:
    """The runtime's clock held at 0 until the mission starts (its epoch in the future).

    The world is built before mission time 0 so that its hardware is served the moment the
    robots start; through this clock its trajectory and its faults are on mission time.
    """

    def __init__(self, rt: LiveRuntime) -> None:
        self.rt = rt

    def now(self) -> float:
        return max(0.0, self.rt.now())

    def call_later(self, delay: float, callback: Callable[[], None]) -> TimerHandle:
        return self.rt.call_later(delay + max(0.0, -self.rt.now()), callback)
