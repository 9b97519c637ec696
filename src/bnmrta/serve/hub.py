"""A mission view shared between the thread that feeds it and the web server's threads.

The run's own thread (the simulation's, or a live runtime's loop) hands over a `Frame` every
tenth of a second: the events since the last frame and every robot's true pose. `ViewHub`
folds it into its `MissionView` under a lock; the server reads snapshots and deltas under the
same lock, so each websocket message is one coalesced batch of everything since the page's
last one, however many events or poses arrived in between.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from bnmrta.core.domain import Mission
from bnmrta.serve.view import MissionView

#: one robot's true state in a frame: id, x, y, battery, alive
Pose = tuple[str, float, float, float, bool]


@dataclass(frozen=True)
class Frame:
    """What a run produced since the previous frame, at mission time `t`."""

    t: float
    events: Sequence[dict[str, Any]] = ()
    poses: Sequence[Pose] = ()
    verdict: str | None = None

    def to_json(self) -> dict[str, Any]:
        """The frame as a message's content (`bnmrta.topics.VIEW`)."""
        return {"t": self.t, "events": list(self.events),
                "poses": [list(p) for p in self.poses], "verdict": self.verdict}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Frame:
        return cls(t=float(d.get("t", 0.0)), events=list(d.get("events", [])),
                   poses=[(str(p[0]), float(p[1]), float(p[2]), float(p[3]), bool(p[4]))
                          for p in d.get("poses", [])],
                   verdict=d.get("verdict"))


@dataclass
class ViewHub:
    """A `MissionView` behind a lock (module docstring)."""

    view: MissionView
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _listeners: list[Callable[[], None]] = field(default_factory=list)

    @classmethod
    def of(cls, mission: Mission) -> ViewHub:
        return cls(MissionView(mission))

    @property
    def mission(self) -> Mission:
        return self.view.mission

    def push(self, frame: Frame) -> None:
        """Fold a frame: its events in order, then the poses."""
        with self._lock:
            v = self.view
            for ev in frame.events:
                v.apply(ev)
            for rid, x, y, battery, alive in frame.poses:
                v.move(frame.t, rid, x, y, battery, alive)
            if frame.t > v.t:
                v.t = frame.t
            if frame.verdict is not None and not v.over:
                v.finish(frame.verdict, frame.t)
            listeners = list(self._listeners)
        for notify in listeners:
            notify()

    def listen(self, notify: Callable[[], None]) -> Callable[[], None]:
        """Call `notify()` (on the feeding thread: it must only hand over) after every
        frame; returns what stops it."""
        with self._lock:
            self._listeners.append(notify)

        def stop() -> None:
            with self._lock:
                if notify in self._listeners:
                    self._listeners.remove(notify)
        return stop

    def push_history(self, events: Sequence[dict[str, Any]],
                     trail: Sequence[tuple[float, str, float, float]]) -> None:
        """Fold a mission's past at once: its events, then its pose samples (time, robot, x,
        y) in time order (batteries follow from the distances until a frame tells)."""
        with self._lock:
            for ev in events:
                self.view.apply(ev)
            for t, rid, x, y in trail:
                self.view.move(t, rid, x, y)

    def rev(self) -> int:
        with self._lock:
            return self.view.rev

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return self.view.snapshot()

    def delta(self, since: int) -> dict[str, Any]:
        with self._lock:
            return self.view.delta(since)

    def part(self, name: str) -> list[dict[str, Any]]:
        """One list of the state (`MissionView.part`)."""
        with self._lock:
            return self.view.part(name)
