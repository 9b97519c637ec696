"""The console of a live team, in the world process: the source of truth for true poses and the
mission's monitor.

`WorldConsole` runs on the world's loop thread. Every frame (a tenth of a wall second) its
`WorldFeed` takes the monitor's and the world's new events and every robot's true pose, folds
them into the hub that `bnmrta launch ... --serve` serves in this process, and sends the same
frame to every console of another process that asked for it (`bnmrta serve --join`): first the
mission so far (`topics.VIEW`, `history`, in parts of at most `PART_BYTES`), then each frame,
addressed to that console only, so robots never receive them. Every message is signed with the
team key like any other; a console that disappears (liveliness) is dropped. With neither a page
nor a joined console, a frame costs nothing: the feed is not even read.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from bnmrta.mission.protocol import plain
from bnmrta.runtime.base import Message, Performative, node_of
from bnmrta.serve.dispatch import TeamDispatch
from bnmrta.serve.feed import WorldFeed
from bnmrta.serve.hub import Frame, ViewHub
from bnmrta.serve.source import HubSource
from bnmrta.topics import LIVELINESS, VIEW, VIEW_SYNC, WORLD_NODE

if TYPE_CHECKING:
    from bnmrta.mission.world_process import WorldProcess

log = logging.getLogger("bnmrta.serve")

#: the world's endpoint for consoles
ENDPOINT = f"{WORLD_NODE}/view"
#: wall seconds between two frames
FRAME = 0.1
#: a history message carries at most about this much JSON (frames are limited to 1 MiB)
PART_BYTES = 256 * 1024
#: trail points per robot sent to a console that joins late
HISTORY_TRAIL = 1000


def viewer_endpoint(node: str) -> str:
    """A joined console's endpoint for the view."""
    return f"{node}/view"


def chunks(items: list[Any], limit: int = PART_BYTES) -> Iterator[list[Any]]:
    """`items` in consecutive lists whose JSON is at most about `limit` bytes each.

    >>> [len(c) for c in chunks(["x" * 10] * 5, limit=30)]
    [2, 2, 1]
    """
    part: list[Any] = []
    size = 0
    for it in items:
        n = len(json.dumps(it, separators=(",", ":"), default=str)) + 1
        if part and size + n > limit:
            yield part
            part, size = [], 0
        part.append(it)
        size += n
    if part:
        yield part


class WorldConsole:
    """The view of a live world, for its own page and for joined consoles (module docstring).

    `serve`: fold frames into `hub` (a page in this process reads it). Create it on the world's
    loop thread, or before the loop runs; `begin` arms its frames.
    """

    def __init__(self, wp: WorldProcess, *, serve: bool, frame: float = FRAME) -> None:
        self.wp, self.rt, self.serve, self.frame = wp, wp.rt, serve, frame
        self.hub = ViewHub.of(wp.mission)
        self.source = HubSource("live", self.hub)
        self.viewers: set[str] = set()
        self.sent = 0
        self._ended = False
        sinks = [self.hub.push] if serve else []
        self.feed = WorldFeed(lambda: (wp.world, wp.monitor), [*sinks, self._broadcast])
        self.rt.subscribe(ENDPOINT, VIEW_SYNC, self._on_sync)
        self.rt.subscribe(ENDPOINT, LIVELINESS, self._on_presence)
        wp.before_end.append(self._last_frame)

    def begin(self) -> None:
        """On the loop: the dispatch of this console's requests, and the frames."""
        if self.serve:
            self.source.dispatch = TeamDispatch(
                self.rt, self.rt.call_soon, self.wp.mission,
                known_tasks=lambda: {t["id"] for t in self.hub.part("tasks")},
                emit=self._emit)
        self.rt.call_later(0.0, self._tick)

    def _emit(self, kind: str, data: dict[str, Any]) -> None:
        """The request sender's events, into the mission's timeline."""
        if self.wp.monitor is not None:
            self.wp.monitor.emit(kind, plain(data))

    def final(self) -> None:
        """Once the world's loop stopped: the last events and the verdict, for this page."""
        if self.serve:      # what arrived after the last frame (the robots' final events)
            self.feed.sinks = [self.hub.push]
            self.feed(verdict=self.wp.verdict or "ended")
            self._ended = True
        if self.serve and not self.hub.view.over:
            self.hub.push(Frame(t=self.hub.view.t, verdict=self.wp.verdict or "ended"))

    def _last_frame(self) -> None:
        """The mission ends: its last events and the verdict, before the robots hear of it
        (the loop may stop before another frame would be due)."""
        if (self.serve or self.viewers) and not self._ended:
            self.feed(verdict=self.wp.verdict or "ended")
        self._ended = True

    def _tick(self) -> None:
        ending = self.wp.verdict if self.wp.ending else None
        if (self.serve or self.viewers) and not self._ended:
            self.feed(verdict=ending or None)
        if ending:
            self._ended = True
            return
        self.rt.call_later(self.frame * self.rt.speed, self._tick)

    # joined consoles

    def _broadcast(self, frame: Frame) -> None:
        if not self.viewers:
            return
        doc = plain(frame.to_json())
        parts = list(chunks(doc["events"])) if doc["events"] else [[]]
        for i, events in enumerate(parts):
            content = {**doc, "events": events, "poses": doc["poses"] if i == 0 else []}
            for v in sorted(self.viewers):
                self._send(v, content)

    def _send(self, viewer: str, content: dict[str, Any]) -> None:
        self.sent += 1
        self.rt.publish(Message(Performative.INFORM, ENDPOINT, VIEW, content,
                                receiver=viewer_endpoint(viewer)))

    def _on_sync(self, msg: Message) -> None:
        """A console asks: send it the mission so far, then every frame."""
        viewer = node_of(msg.sender)
        world, monitor = self.wp.world, self.wp.monitor
        events: list[dict[str, Any]] = []
        trail: list[list[Any]] = []
        if world is not None and monitor is not None:
            events = list(monitor.events[:self.feed.agent_cursor])
            events += [{"kind": e.kind, **e.as_dict()}
                       for e in world.events[:self.feed.world_cursor]]
            events.sort(key=lambda e: float(e.get("t", 0.0)))
            per: dict[str, list[list[Any]]] = {}
            for p in world.trajectory:
                per.setdefault(p.robot, []).append([p.t, p.robot, p.x, p.y])
            trail = sorted((x for pts in per.values() for x in pts[-HISTORY_TRAIL:]),
                           key=lambda x: float(x[0]))
        parts = [*[{"events": c} for c in chunks(plain(events))],
                 *[{"trail": c} for c in chunks(plain(trail))]] or [{}]
        for i, part in enumerate(parts):
            self._send(viewer, {"history": True, "part": i, "parts": len(parts),
                                "started": world is not None, "epoch": self.rt.epoch,
                                "speed": self.rt.speed, **part})
        self.viewers.add(viewer)
        log.info("world: console %s joined (%d events so far)", viewer, len(events))

    def _on_presence(self, msg: Message) -> None:
        node = str(msg.content["node"])
        if not msg.content["alive"] and node in self.viewers:
            self.viewers.discard(node)
            log.info("world: console %s left", node)
