"""The hardware interface: the seam between a robot's execution agents and its body.

The execution agency (hardware control) calls only these methods. The simulated world implements
them for every simulated robot; a real robot's driver implements the same protocol (see
docs/hardware.md), so the agents above it do not change. Calls return at once; completion is
reported through the callbacks, on the runtime's clock.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol, runtime_checkable

from bnmrta.core.domain import Box, Point


@runtime_checkable
class Hardware(Protocol):
    """One robot's sensors and actuators."""

    robot_id: str

    def pose(self) -> Point:
        """Current position in inches."""
        ...

    def battery(self) -> float:
        """Battery voltage."""
        ...

    def alive(self) -> bool:
        """False once the robot has failed (it no longer moves or senses)."""
        ...

    def drive(self, waypoints: Sequence[Point], on_done: Callable[[bool], None]) -> None:
        """Follow the waypoints at the robot's speed; `on_done(True)` on arrival, `False` if
        stopped, blocked by an obstacle, or the robot failed."""
        ...

    def stop(self) -> None:
        """Stop driving (the pending `on_done` gets False)."""
        ...

    def range_scan(self) -> list[Box]:
        """Obstacles the IR range sensor sees within its range now."""
        ...

    def detect_target(self, point: Point, on_done: Callable[[bool], None]) -> None:
        """Look for a target at `point` with the camera; `on_done(found)`."""
        ...

    def move_target(self, src: Point, dst: Point, on_done: Callable[[bool], None]) -> None:
        """Carry the target at `src` to `dst` with the arm; `on_done(success)`."""
        ...


ScanResult = Sequence[Box]
