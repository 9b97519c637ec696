"""A console that joins a running live team from its own process: `bnmrta serve --join`.

It is a team member with the team key (its own zenoh session and liveliness token, node
``console-XXXXXX``): it asks the world for the view (`topics.VIEW_SYNC`, again every two
seconds until answered), folds the history and then every frame the world sends it into its
hub, and learns the verdict from the world's end of mission. Its requests go through the same
`TeamDispatch` as every console's (validated, then a `RequestSender` on this process's loop);
the sender's events go to the world's monitor like a robot's agents' events, so they are in
the mission's timeline, its report and every console's log.
"""

from __future__ import annotations

import logging
import secrets
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bnmrta.mission.protocol import MONITOR, mission_key, plain
from bnmrta.mission.session import load_live_mission, team_key, transport
from bnmrta.runtime.base import Message, Performative
from bnmrta.runtime.live import LiveRuntime
from bnmrta.serve.dispatch import TeamDispatch
from bnmrta.serve.hub import Frame, ViewHub
from bnmrta.serve.live import viewer_endpoint
from bnmrta.serve.source import HubSource
from bnmrta.topics import END, EVENTS, VIEW, VIEW_SYNC, WORLD_NODE

log = logging.getLogger("bnmrta.serve")

#: wall seconds between two requests for the view until the world answers
ASK_EVERY = 2.0


class JoinedTeam:
    """A running team's view in this process (module docstring); `start`, then `close`."""

    def __init__(self, mission_path: str | Path, *, connect: Sequence[str] | None = None,
                 listen: Sequence[str] | None = None, key_file: str | Path | None = None,
                 zenoh_config: str | Path | None = None, mode: str | None = None,
                 node: str | None = None) -> None:
        self.mission = load_live_mission(mission_path)
        key = team_key(key_file)
        self.node = node or f"console-{secrets.token_hex(3)}"
        self.rt = LiveRuntime(mission_key(self.mission), self.node, key,
                              transport=transport(listen, connect, zenoh_config, mode))
        self.hub = ViewHub.of(self.mission)
        self.source = HubSource("join", self.hub)
        self.synced = threading.Event()
        self.ended = threading.Event()
        self.frames = 0
        self._parts: dict[int, dict[str, Any]] = {}
        self._early: list[Frame] = []
        me = viewer_endpoint(self.node)
        self.rt.subscribe(me, VIEW, self._on_view)
        self.rt.subscribe(me, END, self._on_end)

    def start(self) -> JoinedTeam:
        self.rt.start()
        self.rt.call_soon(self._begin)
        return self

    def close(self, timeout: float = 3.0) -> None:
        self.rt.close(timeout=timeout)

    def _begin(self) -> None:
        self.source.dispatch = TeamDispatch(
            self.rt, self.rt.call_soon, self.mission,
            known_tasks=lambda: {t["id"] for t in self.hub.part("tasks")}, emit=self._emit)
        self._ask()

    def _ask(self) -> None:
        if self.synced.is_set() or self.ended.is_set():
            return
        self.rt.publish(Message(Performative.REQUEST, viewer_endpoint(self.node), VIEW_SYNC,
                                {}, receiver=f"{WORLD_NODE}/view"))
        self.rt.call_later(ASK_EVERY * self.rt.speed, self._ask)

    def _emit(self, kind: str, data: dict[str, Any]) -> None:
        """The request sender's events, to the world's monitor (the mission's timeline)."""
        self.rt.publish(Message(Performative.INFORM, viewer_endpoint(self.node), EVENTS,
                                plain({"kind": kind, **data}), receiver=MONITOR))

    def _on_view(self, msg: Message) -> None:
        c = msg.content
        if c.get("history"):
            self._history(c)
            return
        frame = Frame.from_json(c)
        self.frames += 1
        if self.synced.is_set():
            self.hub.push(frame)
        else:
            self._early.append(frame)

    def _history(self, c: dict[str, Any]) -> None:
        if self.synced.is_set():
            return
        self._parts[int(c.get("part", 0))] = c
        if len(self._parts) < int(c.get("parts", 1)):
            return
        epoch, speed = c.get("epoch"), c.get("speed")
        if isinstance(epoch, int | float) and epoch > 0 and isinstance(speed, int | float):
            self.rt.set_clock(float(epoch), float(speed))
        events: list[dict[str, Any]] = []
        trail: list[list[Any]] = []
        for i in sorted(self._parts):
            events += self._parts[i].get("events", [])
            trail += self._parts[i].get("trail", [])
        self.hub.push_history(events, [(float(t), str(rid), float(x), float(y))
                                       for t, rid, x, y in trail])
        for f in self._early:
            self.hub.push(f)
        self._early.clear()
        self.synced.set()
        log.info("%s: joined the view of %s (%d events so far)", self.node,
                 self.mission.name, len(events))

    def _on_end(self, msg: Message) -> None:
        verdict = str(msg.content.get("verdict", "ended"))
        self.hub.push(Frame(t=self.hub.view.t, verdict=verdict))
        self.ended.set()
