"""Messages on the wire: JSON encoding and team-key authentication.

Every frame a live process sends is signed with the team key (HMAC-SHA256), so a process that
does not hold the key can inject no task, bid or award: its frames are rejected and logged, one
line each (rate-limited), naming the claimed sender and the reason. A frame is

    b"BNM1" | HMAC-SHA256(team key, body) (32 bytes) | body

where `body` is the canonical JSON (sorted keys, no spaces, UTF-8, no NaN) of an envelope
`{"v": 1, "node", "boot", "seq", "ts", "msg"}`: the sending process (`node`), a random id of this
run of it (`boot`), a per-run sequence number, the sender's wall-clock time and the message.
Verification checks, in order: the magic (else *unsigned*), the MAC (*bad signature*), the
freshness of `ts` (*stale*: more than `max_age` seconds away from the receiver's clock) and the
sequence number against a sliding window per (node, boot) (*replayed*). A restarted process
draws a new `boot`, so it need not remember its old sequence numbers.

The team key comes from a file (`--key-file` / `load_team_key(path)`) or from the environment
variable `BNMRTA_TEAM_KEY`; its bytes are used as they are (surrounding whitespace stripped) and
must be at least 16 bytes long. `generate_team_key()` makes a suitable one (64 hex characters).

This module has no transport dependency: the simulated runtime may use `roundtrip` to check that
agents only send what the live runtime can carry, and the liveliness conventions
(`LIVELINESS_TOPIC`, `liveliness_message`) so that agents learn of robots appearing and
disappearing the same way on both runtimes.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import math
import os
import secrets
import stat
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bnmrta.runtime.base import Message, Performative
from bnmrta.topics import LIVELINESS

log = logging.getLogger("bnmrta.wire")

MAGIC = b"BNM1"
MAC_LEN = 32
WIRE_VERSION = 1
KEY_ENV = "BNMRTA_TEAM_KEY"
MIN_KEY_LEN = 16
MAX_FRAME = 1 << 20  # bytes; larger frames are rejected before any parsing

# --- presence (robots appearing and disappearing) -------------------------------------------

LIVELINESS_TOPIC = LIVELINESS
"""Topic (`bnmrta.topics.LIVELINESS`) on which a runtime delivers synthetic INFORM messages
when a process appears or disappears. Content: `{"node": str, "alive": bool}`. Sender:
`RUNTIME_SENDER`. A subscriber is told, on subscribing, of every process alive at that moment,
then of every change."""

RUNTIME_SENDER = "runtime"


def liveliness_message(node: str, alive: bool, now: float) -> Message:
    """The synthetic message a runtime delivers locally when `node` appears or disappears."""
    return Message(
        performative=Performative.INFORM,
        sender=RUNTIME_SENDER,
        topic=LIVELINESS_TOPIC,
        content={"node": node, "alive": alive},
        sent_at=now,
    )


# --- errors ----------------------------------------------------------------------------------


class WireError(ValueError):
    """A message cannot be encoded (content not JSON-serialisable) or a key is unusable."""


class Rejected(Exception):
    """A received frame failed verification. `sender` is the claimed one (or "unknown");
    `kind` is one of `REJECTION_KINDS`, `reason` the kind with its details."""

    def __init__(self, sender: str, kind: str, detail: str = "") -> None:
        self.sender = sender
        self.kind = kind
        self.reason = f"{kind} ({detail})" if detail else kind
        super().__init__(f"{sender}: {self.reason}")


REJECTION_KINDS = (
    "oversized", "unsigned", "bad signature", "malformed", "stale", "replayed",
    "misrouted", "bad liveliness token",
)


# --- keys ------------------------------------------------------------------------------------


def generate_team_key() -> str:
    """A fresh random team key (256 bits as 64 hex characters), for a key file or the env."""
    return secrets.token_hex(32)


def _check_key(key: bytes, source: str) -> bytes:
    if len(key) < MIN_KEY_LEN:
        raise WireError(f"team key from {source} is {len(key)} bytes; at least {MIN_KEY_LEN}")
    return key


def load_team_key(path: str | Path | None = None, env: Mapping[str, str] | None = None) -> bytes:
    """The team key from `path` if given, else from `$BNMRTA_TEAM_KEY`.

    A key file readable by group or others is used but warned about, as ssh does for keys.
    """
    if path is not None:
        p = Path(path)
        try:
            raw = p.read_bytes()
            mode = p.stat().st_mode
        except OSError as e:
            raise WireError(f"cannot read team key file {p}: {e.strerror}") from None
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            log.warning("team key file %s is accessible by group or others (chmod 600 it)", p)
        return _check_key(raw.strip(), str(p))
    environ = os.environ if env is None else env
    value = environ.get(KEY_ENV)
    if not value:
        raise WireError(f"no team key: pass a key file or set {KEY_ENV}")
    return _check_key(value.strip().encode("utf-8"), KEY_ENV)


# --- encoding --------------------------------------------------------------------------------


#: one encoder for every frame (`json.dumps` with these options builds one per call)
_CANONICAL = json.JSONEncoder(sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                              allow_nan=False)


def canonical(obj: Any) -> bytes:
    """The one byte encoding of a JSON value that is signed and verified.

    >>> canonical({"b": [1.5, None], "a": "é"})
    b'{"a":"\\xc3\\xa9","b":[1.5,null]}'
    """
    return _CANONICAL.encode(obj).encode("utf-8")


_PERFORMATIVES: dict[Any, Performative] = {p.value: p for p in Performative}


def message_to_dict(msg: Message) -> dict[str, Any]:
    """Every field of the message, as JSON values (the performative as its FIPA name)."""
    out = msg.as_dict()
    out["performative"] = str(msg.performative.value)
    return out


def message_from_dict(d: Mapping[str, Any]) -> Message:
    """The inverse of `message_to_dict`; unknown fields are ignored, so that a newer sender's
    extra fields do not break an older receiver."""
    if not isinstance(d.get("content", {}), dict) or not isinstance(d.get("topic", ""), str):
        raise WireError("not a message: content must be an object and topic a string")
    try:
        kwargs = {name: d[name] for name in Message.FIELDS if name in d}
        kwargs["performative"] = _PERFORMATIVES[d["performative"]]
        return Message(**kwargs)
    except (KeyError, TypeError, ValueError) as e:
        raise WireError(f"not a message: {e}") from None


def encode_message(msg: Message) -> bytes:
    """Canonical JSON of a message, unsigned (what a process without the key would send)."""
    try:
        return canonical(message_to_dict(msg))
    except (TypeError, ValueError) as e:
        raise WireError(
            f"message {msg.performative.value} from {msg.sender} on {msg.topic!r} "
            f"is not JSON-serialisable: {e}"
        ) from None


def roundtrip(msg: Message) -> Message:
    """The message as a live receiver would see it (tuples become lists, int keys strings)."""
    return message_from_dict(json.loads(encode_message(msg)))


# --- signing ---------------------------------------------------------------------------------


class Signer:
    """Seals messages for one process (`node`) with the team key. Thread-safe."""

    def __init__(self, key: bytes, node: str, clock: Callable[[], float] = time.time) -> None:
        self._key = _check_key(key, "argument")
        self.node = node
        self.boot = secrets.token_hex(8)
        self._seq = 0
        self._clock = clock
        self._lock = threading.Lock()

    def seal(self, msg: Message) -> bytes:
        """The signed frame carrying `msg`."""
        d = message_to_dict(msg)
        with self._lock:
            self._seq += 1
            env = {
                "v": WIRE_VERSION,
                "node": self.node,
                "boot": self.boot,
                "seq": self._seq,
                "ts": self._clock(),
                "msg": d,
            }
            try:
                body = canonical(env)
            except (TypeError, ValueError) as e:
                raise WireError(
                    f"message {msg.performative.value} from {msg.sender} on {msg.topic!r} "
                    f"is not JSON-serialisable: {e}"
                ) from None
        return MAGIC + hmac.digest(self._key, body, "sha256") + body

    def tag(self, text: str) -> str:
        """A short MAC of `text` (for liveliness token names, which carry no payload)."""
        return hmac.new(self._key, text.encode("utf-8"), hashlib.sha256).hexdigest()[:32]


@dataclass(frozen=True)
class Envelope:
    """A verified frame: who sent it (process and run), when, and the message."""

    node: str
    boot: str
    seq: int
    ts: float
    msg: Message


class _Window:
    """Sequence numbers seen from one (node, boot): the highest and a bitmap below it."""

    __slots__ = ("bits", "high", "last_ts")

    def __init__(self) -> None:
        self.high = 0
        self.bits = 0  # bit i set: sequence number high - i was seen
        self.last_ts = 0.0

    def accept(self, seq: int, size: int) -> bool:
        if seq > self.high:
            shift = seq - self.high
            self.bits = ((self.bits << shift) | 1) & ((1 << size) - 1) if shift < size else 1
            self.high = seq
            return True
        offset = self.high - seq
        if offset >= size or (self.bits >> offset) & 1:
            return False
        self.bits |= 1 << offset
        return True


def _claimed_sender(body: bytes) -> str:
    """Best-effort sender name of a frame that failed verification, for the log line."""
    try:
        d = json.loads(body)
    except (ValueError, UnicodeDecodeError):
        return "unknown"
    if not isinstance(d, dict):
        return "unknown"
    for key in ("node", "sender"):
        if isinstance(d.get(key), str):
            return str(d[key])[:64]
    inner = d.get("msg")
    if isinstance(inner, dict) and isinstance(inner.get("sender"), str):
        return str(inner["sender"])[:64]
    return "unknown"


class Verifier:
    """Checks frames from the team: signature, freshness, no replay. Thread-safe.

    `max_age` bounds both clock skew between machines and how long a captured frame could be
    replayed; the replay window (`window` sequence numbers per sender run) tolerates reordering.
    """

    def __init__(
        self,
        key: bytes,
        *,
        max_age: float = 30.0,
        window: int = 4096,
        clock: Callable[[], float] = time.time,
        log_interval: float = 1.0,
    ) -> None:
        self._key = _check_key(key, "argument")
        self.max_age = max_age
        self.window = window
        self._clock = clock
        self._seen: dict[tuple[str, str], _Window] = {}
        self._lock = threading.Lock()
        self._log_interval = log_interval
        self._last_log: dict[tuple[str, str], tuple[float, int]] = {}
        self._checks = 0
        self.rejected: dict[str, int] = {}
        """Count of rejected frames by kind (for tests and metrics)."""

    def check(self, frame: bytes) -> Envelope:
        """The verified envelope, or `Rejected` naming the claimed sender and the reason."""
        if len(frame) > MAX_FRAME:
            raise Rejected("unknown", "oversized", f"{len(frame)} bytes")
        if not frame.startswith(MAGIC) or len(frame) < len(MAGIC) + MAC_LEN + 2:
            raise Rejected(_claimed_sender(frame), "unsigned")
        mac = frame[len(MAGIC) : len(MAGIC) + MAC_LEN]
        body = frame[len(MAGIC) + MAC_LEN :]
        # the one-shot C HMAC (the same digest as `hmac.new`, without its Python object)
        if not hmac.compare_digest(mac, hmac.digest(self._key, body, "sha256")):
            raise Rejected(_claimed_sender(body), "bad signature")
        try:
            env = json.loads(body)
            node, boot, seq, ts = env["node"], env["boot"], env["seq"], env["ts"]
            if env.get("v") != WIRE_VERSION:
                raise ValueError(f"wire version {env.get('v')!r}")
            if not (isinstance(node, str) and isinstance(boot, str) and isinstance(seq, int)):
                raise ValueError("bad envelope fields")
            if not isinstance(ts, int | float) or not math.isfinite(ts):
                raise ValueError("bad timestamp")
            msg = message_from_dict(env["msg"])
        except (ValueError, KeyError, TypeError) as e:
            raise Rejected(_claimed_sender(body), "malformed", str(e)) from None
        now = self._clock()
        if abs(now - ts) > self.max_age:
            raise Rejected(node, "stale", f"sent {now - ts:+.1f} s ago, limit {self.max_age:g} s")
        with self._lock:
            w = self._seen.get((node, boot))
            if w is None:
                w = self._seen[(node, boot)] = _Window()
            if not w.accept(seq, self.window):
                raise Rejected(node, "replayed", f"seq {seq} of run {boot}")
            w.last_ts = max(w.last_ts, float(ts))
            self._checks += 1
            if self._checks % 1024 == 0:
                self._prune(now)
        return Envelope(node=node, boot=boot, seq=seq, ts=float(ts), msg=msg)

    def _prune(self, now: float) -> None:
        """Forget runs silent for longer than `max_age`: any frame of theirs is now stale."""
        old = [k for k, w in self._seen.items() if now - w.last_ts > 2 * self.max_age]
        for k in old:
            del self._seen[k]

    def verify(self, frame: bytes, where: str = "") -> Envelope | None:
        """`check`, but a rejected frame is logged (one line) and None returned."""
        try:
            return self.check(frame)
        except Rejected as r:
            self.note_rejected(r, where)
            return None

    def check_tag(self, text: str, tag: str) -> bool:
        """True if `tag` is `Signer.tag(text)` under the team key."""
        want = hmac.new(self._key, text.encode("utf-8"), hashlib.sha256).hexdigest()[:32]
        return hmac.compare_digest(want, tag)

    def note_rejected(self, r: Rejected, where: str = "") -> None:
        """Count and log a rejection, at most one line per (sender, reason kind) a second."""
        kind = r.kind
        with self._lock:
            self.rejected[kind] = self.rejected.get(kind, 0) + 1
            now = time.monotonic()
            last, suppressed = self._last_log.get((r.sender, kind), (-math.inf, 0))
            if now - last < self._log_interval:
                self._last_log[(r.sender, kind)] = (last, suppressed + 1)
                return
            self._last_log[(r.sender, kind)] = (now, 0)
        more = f" ({suppressed} similar suppressed)" if suppressed else ""
        on = f" on {where}" if where else ""
        log.warning("rejected message from %r%s: %s%s", r.sender, on, r.reason, more)
