"""Frames from a running mission: what its monitor and its world logged since the last frame,
and the true pose, battery and health of every robot.

Poses are where each robot is at the frame's instant (`World.pose_now`, part-way through its
motion tick), so a page moves robots ten times a second however coarse the world's tick.
A `WorldFeed` is called on the run's own thread (the simulation's, or the live world's loop),
where the world and the monitor may be read without locks, and hands each `Frame` to its
sinks: a `ViewHub` that a console serves, a broadcast to consoles of other processes. The world
and the monitor of a live mission exist only once it has started, so they are looked up on
every call.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from bnmrta.serve.hub import Frame

if TYPE_CHECKING:
    from bnmrta.mission.monitor import Monitor
    from bnmrta.world.sim import World

Sink = Callable[[Frame], None]


class WorldFeed:
    """Frame by frame, the new events of a monitor and a world and the robots' true state."""

    def __init__(self, source: Callable[[], tuple[World | None, Monitor | None]],
                 sinks: Sequence[Sink]) -> None:
        self.source = source
        self.sinks = list(sinks)
        #: how many of the monitor's and the world's events earlier frames carried
        self.agent_cursor = 0
        self.world_cursor = 0
        #: frames made so far
        self.frames = 0

    def __call__(self, verdict: str | None = None) -> Frame | None:
        """Make the next frame and hand it to every sink (None before the mission starts)."""
        world, monitor = self.source()
        if world is None or monitor is None:
            return None
        events: list[dict[str, Any]] = list(monitor.events[self.agent_cursor:])
        self.agent_cursor += len(events)
        wev = world.events[self.world_cursor:]
        self.world_cursor += len(wev)
        if wev:
            events.extend({"kind": e.kind, **e.as_dict()} for e in wev)
            events.sort(key=lambda e: float(e.get("t", 0.0)))
        poses = [(rid, *world.pose_now(rid), r.battery, r.alive)
                 for rid, r in world.robots.items()]
        frame = Frame(t=world.now(), events=events, poses=poses, verdict=verdict)
        self.frames += 1
        for sink in self.sinks:
            sink(frame)
        return frame
