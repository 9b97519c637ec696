"""The runtime interface agents are written against: messages, timers, a clock, a knowledge base.

An agent never touches sockets, threads or the wall clock. It is handed a `Runtime` and uses only
what this module declares, so the same agent runs unchanged on the simulated runtime (one process,
simulated time, a lossy simulated network) and on the live one (one process per robot, the wall
clock, eclipse-zenoh).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol, runtime_checkable


class Performative(StrEnum):
    """FIPA-ACL communicative acts used by the MRTA process and the information agents."""

    CFP = "cfp"                      # announcement: call for proposals
    PROPOSE = "propose"              # submission: bids
    ACCEPT = "accept-proposal"       # award
    REJECT = "reject-proposal"       # not awarded / withdrawn
    INFORM = "inform"                # facts: poses, map updates, task status, heartbeats
    FAILURE = "failure"              # an action failed (robot fault, blocked task)
    REQUEST = "request"              # ask an agent to act (e.g. execute a task)
    AGREE = "agree"
    REFUSE = "refuse"


_ids = itertools.count(1)


@dataclass(frozen=True)
class Message:
    """A FIPA-ACL-like message published on a topic.

    `receiver` None means every subscriber of the topic. `content` must be JSON-serialisable so
    the live runtime can send it as is.
    """

    performative: Performative
    sender: str
    topic: str
    content: dict[str, Any] = field(default_factory=dict)
    receiver: str | None = None
    conversation_id: str = ""
    in_reply_to: str = ""
    msg_id: str = field(default_factory=lambda: f"m{next(_ids)}")
    sent_at: float = 0.0


class TimerHandle(Protocol):
    def cancel(self) -> None: ...


Handler = Callable[[Message], None]


@runtime_checkable
class Runtime(Protocol):
    """What an agent may use. Implemented by `bnmrta.runtime.sim` and `bnmrta.runtime.live`."""

    def now(self) -> float:
        """Seconds since the mission started (simulated or wall clock)."""
        ...

    def publish(self, msg: Message) -> None:
        """Send a message on its topic (possibly lost, delayed or duplicated by the network)."""
        ...

    def subscribe(self, endpoint: str, topic: str, handler: Handler) -> None:
        """Deliver messages on `topic` addressed to everyone or to `endpoint`."""
        ...

    def unsubscribe(self, endpoint: str) -> None:
        """Stop every delivery to `endpoint` (an agent that stopped or died)."""
        ...

    def call_later(self, delay: float, callback: Callable[[], None]) -> TimerHandle:
        """Run `callback` after `delay` seconds of mission time."""
        ...
