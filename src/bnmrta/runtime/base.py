"""The runtime interface agents are written against: messages, timers, a clock.

An agent never touches sockets, threads or the wall clock. It is handed a `Runtime` (and its
robot's knowledge base, `bnmrta.kb`) and uses only what this module declares, so the same agent
runs unchanged on the simulated runtime (one process, simulated time, a lossy simulated network:
`bnmrta.runtime.sim`) and on a live one (one process per robot, the wall clock, a real network).

Addressing: an *endpoint* is ``"NODE/AGENT"`` (``"R3/planning"``); a *node* is one robot's
computer. A message's `receiver` is None (every subscriber of the topic), a node (every endpoint
of that node subscribed to the topic) or one endpoint.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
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
    REQUEST = "request"              # ask an agent to act (start an MRTA process, execute a task)
    AGREE = "agree"                  # acknowledgement of an award or a request
    REFUSE = "refuse"


def node_of(endpoint: str) -> str:
    """The node part of ``"NODE/AGENT"`` (the endpoint itself when it has no slash)."""
    return endpoint.split("/", 1)[0]


@dataclass(frozen=True)
class Message:
    """A FIPA-ACL-like message published on a topic.

    `receiver` None means every subscriber of the topic. `content` must be JSON-serialisable so
    a live runtime can send it as is. The runtime stamps `msg_id` and `sent_at` on publish.
    """

    performative: Performative
    sender: str
    topic: str
    content: dict[str, Any] = field(default_factory=dict)
    receiver: str | None = None
    conversation_id: str = ""
    in_reply_to: str = ""
    msg_id: str = ""
    sent_at: float = 0.0

    def stamped(self, msg_id: str, sent_at: float) -> Message:
        """A copy with the runtime's id and send time (what every runtime does on publish):
        the frozen dataclass's fields copied into a new instance at once (`__init__` sets them
        one by one through `object.__setattr__`, and `dataclasses.replace` costs more again;
        a simulated mission publishes thousands, a live robot a few dozen a second).

        >>> Message(Performative.INFORM, "R1/a", "t").stamped("m7", 2.5).msg_id
        'm7'
        """
        out: Message = object.__new__(Message)
        out.__dict__.update(self.__dict__, msg_id=msg_id, sent_at=sent_at)
        return out

    def to_json(self) -> str:
        """The wire form (what a live runtime sends)."""
        return json.dumps(asdict(self), separators=(",", ":"), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Message:
        d = json.loads(text)
        d["performative"] = Performative(d["performative"])
        return cls(**d)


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
