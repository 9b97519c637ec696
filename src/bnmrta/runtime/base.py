"""The runtime interface agents are written against: messages, timers, a clock.

An agent never touches sockets, threads or the wall clock. It is handed a `Runtime` (and its
robot's knowledge base, `bnmrta.kb`) and uses only what this module declares, so the same agent
runs unchanged on the simulated runtime (one process, simulated time, a lossy simulated network:
`bnmrta.runtime.sim`) and on a live one (one process per robot, the wall clock, a real network).

Messages, their performatives and the endpoints they are addressed to are defined in
`bnmrta.runtime.message` (compiled with the simulation's hot modules) and named here too.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

# the message types agents send: defined in `message`, named here too, where agents find the
# rest of what they are written against
from bnmrta.runtime.message import Message as Message
from bnmrta.runtime.message import Performative as Performative
from bnmrta.runtime.message import node_of as node_of


class TimerHandle(Protocol):
    def cancel(self) -> None: ...


class Clock(Protocol):
    """The part of `Runtime` that only keeps time: what the world and the mission monitor use."""

    def now(self) -> float: ...

    def call_later(self, delay: float, callback: Callable[[], None]) -> TimerHandle: ...


Handler = Callable[[Message], None]


@runtime_checkable
class Runtime(Protocol):
    """What an agent may use. Implemented by `bnmrta.runtime.sim` (and a live runtime)."""

    def now(self) -> float:
        """Seconds since the mission started (simulated or wall clock)."""
        ...

    def publish(self, msg: Message) -> None:
        """Send a message on its topic (possibly lost, delayed or duplicated by the network)."""
        ...

    def subscribe(self, endpoint: str, topic: str, handler: Handler) -> None:
        """Deliver messages on `topic` addressed to everyone, to `endpoint` or to its node."""
        ...

    def unsubscribe(self, endpoint: str) -> None:
        """Stop every delivery to `endpoint` (an agent that stopped or died)."""
        ...

    def call_later(self, delay: float, callback: Callable[[], None]) -> TimerHandle:
        """Run `callback` after `delay` seconds of mission time."""
        ...
