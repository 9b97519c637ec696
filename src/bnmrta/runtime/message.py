"""What agents say to each other: FIPA-ACL performatives, endpoints and the message itself.

An *endpoint* is ``"NODE/AGENT"`` (``"R3/planning"``); a *node* is one robot's computer. A
message's `receiver` is None (every subscriber of the topic), a node (every endpoint of that
node subscribed to the topic) or one endpoint. `bnmrta.runtime.base` declares how messages
are published and delivered; `bnmrta.runtime.wire` how a live runtime encodes them.
"""

from __future__ import annotations

import json
from enum import StrEnum
from typing import Any, Final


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
    """The node part of ``"NODE/AGENT"`` (the endpoint itself when it has no slash).

    >>> node_of("R3/planning"), node_of("R3")
    ('R3', 'R3')
    """
    return endpoint.split("/", 1)[0]


class Message:
    """A FIPA-ACL-like message published on a topic.

    `receiver` None means every subscriber of the topic. `content` must be JSON-serialisable so
    a live runtime can send it as is. The runtime stamps `msg_id` and `sent_at` on publish
    (`stamped`).

    Immutable: its fields are `Final` (mypy rejects rebinding one; the compiled build refuses
    it at run time). A plain class, not a frozen dataclass: a simulated mission makes about
    1,300 (Chapter 9), and a frozen dataclass sets each field through `object.__setattr__` in
    a generated `__init__` that even the compiled build runs as Python (`docs/compiled.md`).

    >>> m = Message(Performative.INFORM, "R1/a", "t", {"x": 1}).stamped("m7", 2.5)
    >>> m.msg_id, m.sent_at, m.content
    ('m7', 2.5, {'x': 1})
    >>> Message.from_json(m.to_json()) == m
    True
    """

    __slots__ = ("content", "conversation_id", "in_reply_to", "msg_id", "performative",
                 "receiver", "sender", "sent_at", "topic")

    #: the fields in order: the constructor's arguments and the wire form's keys
    FIELDS: Final = ("performative", "sender", "topic", "content", "receiver",
                     "conversation_id", "in_reply_to", "msg_id", "sent_at")

    def __init__(self, performative: Performative, sender: str, topic: str,
                 content: dict[str, Any] | None = None, receiver: str | None = None,
                 conversation_id: str = "", in_reply_to: str = "", msg_id: str = "",
                 sent_at: float = 0.0) -> None:
        self.performative: Final[Performative] = performative
        self.sender: Final[str] = sender
        self.topic: Final[str] = topic
        self.content: Final[dict[str, Any]] = {} if content is None else content
        self.receiver: Final[str | None] = receiver
        self.conversation_id: Final[str] = conversation_id
        self.in_reply_to: Final[str] = in_reply_to
        self.msg_id: Final[str] = msg_id
        self.sent_at: Final[float] = sent_at

    def _values(self) -> tuple[object, ...]:
        return (self.performative, self.sender, self.topic, self.content, self.receiver,
                self.conversation_id, self.in_reply_to, self.msg_id, self.sent_at)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Message):
            return NotImplemented
        return self._values() == other._values()

    def __repr__(self) -> str:
        fields = ", ".join(f"{name}={value!r}"
                           for name, value in zip(self.FIELDS, self._values(), strict=True))
        return f"Message({fields})"

    def stamped(self, msg_id: str, sent_at: float) -> Message:
        """A copy with the runtime's id and send time (what every runtime does on publish)."""
        return Message(self.performative, self.sender, self.topic, self.content, self.receiver,
                       self.conversation_id, self.in_reply_to, msg_id, sent_at)

    def as_dict(self) -> dict[str, Any]:
        """Every field by name (the content itself, not a copy)."""
        return dict(zip(self.FIELDS, self._values(), strict=True))

    def to_json(self) -> str:
        """The wire form (what a live runtime sends)."""
        return json.dumps(self.as_dict(), separators=(",", ":"), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Message:
        d = json.loads(text)
        d["performative"] = Performative(d["performative"])
        return cls(**d)
