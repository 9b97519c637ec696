"""The live runtime: the `Runtime` protocol over eclipse-zenoh, on the wall clock.

One `LiveRuntime` per process (a robot, the world, a tool). Agents get the same guarantees as
on the simulated runtime: every handler and every timer runs on one thread, the runtime's event
loop, so agents need no locks; `publish` never calls a handler re-entrantly.

Key expressions, for a mission named M:

- `bnmrta/M/all/<topic>` and `bnmrta/M/to/<node>/<topic>`: team messages to everyone or to
  one node, one signed frame each (see `bnmrta.runtime.wire`);
- `bnmrta/M/alive/<node>/<boot>/<tag>`: one zenoh liveliness token per process; `tag` is a MAC
  of the rest under the team key, so a process without the key cannot fake a team member;
- `bnmrta/M/epoch/<node>`: a queryable answering the mission epoch, so a process started (or
  restarted) without `--epoch` adopts the clock of the processes already running.

Presence: when a process appears or disappears (its liveliness token is declared, or its
session ends, cleanly or not), every subscriber of `wire.LIVELINESS_TOPIC` gets a synthetic
INFORM `{"node", "alive"}` from sender `"runtime"`; subscribing to that topic first replays who
is alive now. The simulated runtime can offer the same with `wire.liveliness_message`.

Every blocking step (opening the session, the epoch query, joining the loop, closing) has a
timeout. Peer to peer on loopback by default; multicast scouting is off unless asked for.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import json
import logging
import re
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, TypeVar

import zenoh

from bnmrta.runtime.base import Handler, Message, Performative, TimerHandle, node_of
from bnmrta.runtime.wire import (
    LIVELINESS_TOPIC,
    Rejected,
    Signer,
    Verifier,
    liveliness_message,
)

log = logging.getLogger("bnmrta.live")

_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")
T = TypeVar("T")

DEFAULT_LISTEN = ("tcp/127.0.0.1:0",)


def _check_name(what: str, name: str, allow_slash: bool = False) -> str:
    """Names become key-expression chunks: no wildcards, no empty chunks."""
    parts = name.split("/") if allow_slash else [name]
    if not name or not all(_CHUNK.match(p) for p in parts):
        raise ValueError(f"{what} {name!r}: use letters, digits, '_', '.', '-'")
    return name


@dataclass(frozen=True)
class TransportConfig:
    """How this process reaches the team. `None` fields keep the value from `zenoh_config`
    (a zenoh JSON5 file, e.g. with TLS and access control), else the loopback defaults."""

    listen: Sequence[str] | None = None
    """Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`; default an ephemeral loopback port."""
    connect: Sequence[str] | None = None
    """Endpoints to connect to (another process, or a zenoh router)."""
    mode: Literal["peer", "client"] | None = None
    """`peer` (default): peer to peer; `client`: through a zenoh router given in `connect`."""
    multicast: bool | None = None
    """Multicast scouting (discovery on the LAN); off by default."""
    lease: float | None = None
    """Seconds without traffic before a silent peer is declared gone (default 10, zenoh's own:
    a keep-alive every lease / 4 on each link is most of an idle mesh's CPU)."""
    zenoh_config: str | Path | None = None

    def to_zenoh(self) -> zenoh.Config:
        """The zenoh configuration: the file's, with the explicit fields written over it."""
        base = self.zenoh_config is None
        cfg = zenoh.Config.from_file(str(self.zenoh_config)) if not base else zenoh.Config()
        mode = self.mode or ("peer" if base else None)
        listen = self.listen if self.listen is not None else (DEFAULT_LISTEN if base else None)
        if mode == "client" and self.listen is None:
            listen = ()
        connect = self.connect if self.connect is not None else (() if base else None)
        multicast = self.multicast if self.multicast is not None else (False if base else None)
        lease = self.lease if self.lease is not None else (10.0 if base else None)
        settings: dict[str, Any] = {
            "mode": mode,
            "listen/endpoints": None if listen is None else list(listen),
            "connect/endpoints": None if connect is None else list(connect),
            "scouting/multicast/enabled": multicast,
            "transport/link/tx/lease": None if lease is None else round(lease * 1000),
            "transport/link/tx/keep_alive": None if lease is None else 4,
        }
        for key, value in settings.items():
            if value is not None:
                cfg.insert_json5(key, json.dumps(value))
        if base:
            # Reconnect quickly to a peer that is not up yet or came back.
            retry = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}
            cfg.insert_json5("connect/retry", json.dumps(retry))
            # A stuck peer may block a publication this long (µs) before its link is closed.
            cfg.insert_json5(
                "transport/link/tx/queue/congestion_control/block/wait_before_close", "2000000"
            )
        return cfg


class _Timer:
    __slots__ = ("callback", "cancelled", "due")

    def __init__(self, due: float, callback: Callable[[], None]) -> None:
        self.due = due
        self.callback = callback
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True


def _check_speed(speed: float) -> float:
    if not (speed > 0 and speed < 1e6):
        raise ValueError(f"speed {speed!r}: mission seconds per wall second, > 0")
    return float(speed)


def _call_with_timeout(fn: Callable[[], T], timeout: float, what: str) -> T:
    """Run a blocking zenoh call on a helper thread, so a hang becomes a TimeoutError."""
    box: list[T] = []
    err: list[BaseException] = []

    def run() -> None:
        try:
            box.append(fn())
        except BaseException as e:
            err.append(e)

    t = threading.Thread(target=run, name=f"bnmrta-{what}", daemon=True)
    t.start()
    t.join(timeout)
    if t.is_alive():
        raise TimeoutError(f"{what} did not finish within {timeout:g} s")
    if err:
        raise err[0]
    return box[0]


class LiveRuntime:
    """The `Runtime` protocol for one process of a live team.

    `node` names the process (a robot id, `world`, ...); `key` is the team key. `epoch` is the
    mission start as a Unix time; without it the runtime asks the running team and, if nobody
    answers within `epoch_timeout`, starts the mission clock itself. `speed` > 1 runs mission
    time faster than the wall clock (tests, demos); every process of a team must use the same.
    """

    def __init__(
        self,
        mission: str,
        node: str,
        key: bytes,
        *,
        transport: TransportConfig | None = None,
        epoch: float | None = None,
        epoch_timeout: float = 1.0,
        max_age: float = 30.0,
        open_timeout: float = 10.0,
        speed: float = 1.0,
    ) -> None:
        self.mission = _check_name("mission name", mission)
        self.node = _check_name("node id", node)
        self.transport = transport or TransportConfig()
        self.prefix = f"bnmrta/{mission}"
        self._signer = Signer(key, node)
        self.verifier = Verifier(key, max_age=max_age)
        self._epoch_arg = epoch
        self._epoch_timeout = epoch_timeout
        self._open_timeout = open_timeout
        self.epoch = 0.0
        self.speed = _check_speed(speed)
        self._mono0 = time.monotonic()
        self._offset = 0.0  # now() = (monotonic() - _mono0) * speed + _offset

        # The event loop.
        self._cond = threading.Condition()
        self._ready: deque[Callable[[], None]] = deque()
        self._timers: list[tuple[float, int, _Timer]] = []
        self._tseq = itertools.count()
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._stopped = threading.Event()
        self.handler_errors = 0
        self.published = 0  # frames sent to the team
        self.local_published = 0  # messages that stayed in this process (the local bus)
        #: called before a frame leaves this process (not for a local delivery): a sender that
        #: holds messages back to merge them (a robot's event batch) sends them first, so what
        #: happened before a message reaches the team before what follows from it
        self.before_send: Callable[[], None] | None = None
        self.received = 0  # frames from the team that passed verification

        # Subscriptions (touched on the loop thread, and by callers before start).
        self._lock = threading.RLock()
        self._subs: dict[str, dict[str, Handler]] = {}  # topic -> endpoint -> handler
        self._msg_seq = itertools.count(1)  # next() is atomic: publish from any thread
        self._zsubs: dict[str, Any] = {}
        self._nodes: set[str] = set()  # nodes whose addressed messages this process receives
        self._pubs: dict[str, Any] = {}
        self._keys: dict[tuple[str, str | None], str] = {}

        # Presence: node -> boots alive; endpoints whose initial replay has not run yet.
        self._boots: dict[str, set[str]] = {}
        self._presence_pending: set[str] = set()

        self._session: zenoh.Session | None = None
        self._token: Any = None
        self._alive_sub: Any = None
        self._queryable: Any = None
        self._closed = False

    # --- lifecycle ---------------------------------------------------------------------------

    @property
    def boot(self) -> str:
        """The random id of this run of the process (a restart gets a new one)."""
        return self._signer.boot

    def set_clock(self, epoch: float, speed: float | None = None) -> None:
        """Put mission time 0 at the Unix time `epoch` (and run `speed` mission seconds per
        wall second). Timers keep their mission times: they fire by the new clock."""
        with self._cond:
            if speed is not None:
                self.speed = _check_speed(speed)
            self.epoch = float(epoch)
            self._mono0 = time.monotonic()
            self._offset = (time.time() - self.epoch) * self.speed
            self._cond.notify_all()

    def start(self) -> LiveRuntime:
        """Open the zenoh session, agree on the epoch, announce liveliness, start the loop."""
        if self._session is not None:
            return self
        cfg = self.transport.to_zenoh()
        self._session = _call_with_timeout(
            lambda: zenoh.open(cfg), self._open_timeout, "opening the zenoh session"
        )
        s = self._session
        self.set_clock(self._epoch_arg if self._epoch_arg is not None else self._agree_epoch())
        self._queryable = s.declare_queryable(f"{self.prefix}/epoch/{self.node}", self._on_query)
        self._thread = threading.Thread(target=self._run, name=f"bnmrta-loop-{self.node}")
        self._thread.daemon = True
        self._thread.start()
        # Subscribers before the token: whoever sees us alive can already reach us.
        with self._lock:
            self._nodes.add(self.node)
            self._sync_zsubs()
        self._alive_sub = s.liveliness().declare_subscriber(
            f"{self.prefix}/alive/**", self._on_token_sample, history=True
        )
        token_key = f"{self.prefix}/alive/{self.node}/{self.boot}"
        tag = self._signer.tag(f"{self.mission}/{self.node}/{self.boot}")
        self._token = s.liveliness().declare_token(f"{token_key}/{tag}")
        log.info("%s: joined mission %s (epoch %.3f, run %s, zenoh mode %s)", self.node,
                 self.mission, self.epoch, self.boot, json.loads(cfg.get_json("mode")))
        return self

    def __enter__(self) -> LiveRuntime:
        return self.start()

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def stop(self) -> None:
        """Ask the loop to stop (from any thread, a handler included); `close` finishes."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()

    def wait(self, timeout: float) -> bool:
        """Block until the loop stopped (True) or `timeout` seconds passed (False)."""
        return self._stopped.wait(timeout)

    def close(self, timeout: float = 5.0) -> None:
        """Stop the loop, withdraw the liveliness token, close the session. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self.stop()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout)
            if t.is_alive():
                log.warning("%s: event loop still busy after %g s; closing anyway",
                            self.node, timeout)
        s = self._session
        if s is None:
            self._stopped.set()
            return

        def shut() -> None:
            for ent in [self._token, self._alive_sub, self._queryable,
                        *self._zsubs.values(), *self._pubs.values()]:
                if ent is not None:
                    with contextlib.suppress(Exception):
                        ent.undeclare()
            s.close()  # type: ignore[no-untyped-call]  # the stub lacks "-> None"

        try:
            _call_with_timeout(shut, timeout, "closing the zenoh session")
        except TimeoutError as e:
            log.warning("%s: %s", self.node, e)
        self._zsubs.clear()
        self._pubs.clear()
        self._stopped.set()

    # --- the Runtime protocol ----------------------------------------------------------------

    def now(self) -> float:
        """Mission seconds since the epoch, on this process's monotonic clock."""
        return (time.monotonic() - self._mono0) * self.speed + self._offset

    def publish(self, msg: Message) -> None:
        """Stamp, sign and send `msg`; local subscribers get it through the loop too.

        Broadcasts go to `bnmrta/M/all/<topic>`, addressed messages to
        `bnmrta/M/to/<node>/<topic>`, so a bid reaches only the auctioneer's process. A message
        to a node hosted by this process (a robot's local bus) never leaves it, and local
        subscribers get the message object itself, as on the simulated runtime: a robot's
        agents exchange a dozen local messages a second, and encoding each to JSON and back
        was an eighth of a live robot's CPU.
        """
        if msg.topic == LIVELINESS_TOPIC:
            raise ValueError(f"{LIVELINESS_TOPIC!r} is delivered by the runtime, not published")
        key = self._key(msg.topic, msg.receiver)
        msg = msg.stamped(f"m{next(self._msg_seq)}.{self.node}.{self.boot[:6]}", self.now())
        if msg.receiver is not None and node_of(msg.receiver) in self._nodes:
            self.local_published += 1
            self._post(lambda: self._dispatch(msg))
            return
        if self.before_send is not None:
            self.before_send()
        frame = self._signer.seal(msg)  # also checks that the message is JSON
        self._post(lambda: self._dispatch(msg))
        s = self._session
        if s is None or self._closed:
            log.debug("%s: not connected; %s on %s kept local", self.node,
                      msg.performative.value, msg.topic)
            return
        pub = self._pubs.get(key)
        if pub is None:
            with self._lock:
                pub = self._pubs.get(key)
                if pub is None:
                    pub = self._pubs[key] = s.declare_publisher(
                        key, congestion_control=zenoh.CongestionControl.BLOCK, express=True
                    )
        try:
            pub.put(frame)
            self.published += 1
        except zenoh.ZError as e:
            log.warning("%s: could not publish on %s: %s", self.node, key, e)

    def subscribe(self, endpoint: str, topic: str, handler: Handler) -> None:
        """Deliver messages on `topic` addressed to all, to `endpoint` or to its node.

        One handler per (endpoint, topic), as on the simulated runtime: a second subscription
        replaces the first.
        """
        if topic != LIVELINESS_TOPIC:
            _check_name("topic", topic, allow_slash=True)
        _check_name("node", node_of(endpoint))
        with self._lock:
            self._subs.setdefault(topic, {})[endpoint] = handler
            if topic == LIVELINESS_TOPIC:
                # Changes reach it only after the replay, which runs on the loop and so sees
                # exactly the changes processed before it: no duplicate, no stale "alive".
                self._presence_pending.add(endpoint)
                self._post(lambda: self._replay_presence(endpoint, handler))
            else:
                self._sync_zsubs()

    def unsubscribe(self, endpoint: str) -> None:
        """Stop every delivery to `endpoint`."""
        with self._lock:
            self._presence_pending.discard(endpoint)
            for topic in list(self._subs):
                eps = self._subs[topic]
                eps.pop(endpoint, None)
                if not eps:
                    del self._subs[topic]

    def call_later(self, delay: float, callback: Callable[[], None]) -> TimerHandle:
        """Run `callback` on the loop after `delay` mission seconds (from any thread)."""
        timer = _Timer(self.now() + max(0.0, delay), callback)
        with self._cond:
            heapq.heappush(self._timers, (timer.due, next(self._tseq), timer))
            self._cond.notify()
        return timer

    # --- beyond the protocol -----------------------------------------------------------------

    def call_soon(self, callback: Callable[[], None]) -> None:
        """Run `callback` on the loop as soon as possible (from any thread)."""
        self._post(callback)

    def run_sync(self, fn: Callable[[], T], timeout: float = 5.0) -> T:
        """Run `fn` on the loop and return its result: how other threads read agent state."""
        if threading.current_thread() is self._thread:
            return fn()
        done = threading.Event()
        box: list[T] = []
        err: list[BaseException] = []

        def job() -> None:
            try:
                box.append(fn())
            except BaseException as e:
                err.append(e)
            finally:
                done.set()

        self._post(job)
        if not done.wait(timeout):
            raise TimeoutError(f"the event loop did not run the call within {timeout:g} s")
        if err:
            raise err[0]
        return box[0]

    def alive_nodes(self) -> set[str]:
        """The processes alive now (this one included once its token is seen)."""
        with self._lock:
            return set(self._boots)

    def peers(self) -> int:
        """Number of zenoh peers this session is directly connected to."""
        s = self._session
        return 0 if s is None else len(list(s.info.peers_zid()))

    # --- internals ---------------------------------------------------------------------------

    def _key(self, topic: str, receiver: str | None) -> str:
        """The key expression of a message (checked once per topic and receiver, then cached:
        every frame sent or received asks)."""
        k = self._keys.get((topic, receiver))
        if k is None:
            _check_name("topic", topic, allow_slash=True)
            if receiver is None:
                k = f"{self.prefix}/all/{topic}"
            else:
                k = f"{self.prefix}/to/{_check_name('receiver node', node_of(receiver))}/{topic}"
            if len(self._keys) > 4096:
                self._keys.clear()
            self._keys[(topic, receiver)] = k
        return k

    def _post(self, fn: Callable[[], None]) -> None:
        with self._cond:
            if self._stopping:
                return
            self._ready.append(fn)
            self._cond.notify()

    def _run(self) -> None:
        """The event loop: ready callbacks first, then due timers, else sleep until the next."""
        try:
            while True:
                with self._cond:
                    item: Callable[[], None] | None = None
                    while not self._stopping:
                        if self._ready:
                            item = self._ready.popleft()
                            break
                        if self._timers:
                            due, _, timer = self._timers[0]
                            wait = (due - self.now()) / self.speed
                            if wait <= 0:
                                heapq.heappop(self._timers)
                                if timer.cancelled:
                                    continue
                                item = timer.callback
                                break
                            self._cond.wait(min(wait, 0.5))
                        else:
                            self._cond.wait(0.5)
                    if item is None:
                        return
                try:
                    item()
                except Exception:
                    self.handler_errors += 1
                    log.exception("%s: a callback failed", self.node)
        finally:
            self._stopped.set()

    def _sync_zsubs(self) -> None:
        """Declare one zenoh subscriber for every broadcast and one per node hosted here.

        Wildcards, declared once at start rather than per topic: an agent's later subscription
        needs no network round trip, so nothing sent right after it can be missed. Called with
        `_lock` held.
        """
        if self._session is None:
            return
        for ep in {ep for eps in self._subs.values() for ep in eps}:
            self._nodes.add(node_of(ep))
        want = [f"{self.prefix}/all/**", *(f"{self.prefix}/to/{n}/**" for n in self._nodes)]
        for key in want:
            if key not in self._zsubs:
                self._zsubs[key] = self._session.declare_subscriber(
                    key, self._on_sample, allowed_origin=zenoh.Locality.REMOTE
                )

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """The zenoh callback (on a zenoh thread): hand the frame to the loop, nothing more."""
        key = str(sample.key_expr)
        frame = sample.payload.to_bytes()
        self._post(lambda: self._on_frame(key, frame))

    def _on_frame(self, key: str, frame: bytes) -> None:
        env = self.verifier.verify(frame, where=key)
        if env is None:
            return
        msg = env.msg
        if env.node == self.node and env.boot == self.boot:
            # Never legitimate (own frames are delivered locally, zenoh's echo is off): one of
            # ours sent back by someone else, which the replay window has not seen.
            self.verifier.note_rejected(Rejected(env.node, "replayed", "own frame"), key)
            return
        try:
            expected = self._key(msg.topic, msg.receiver)
        except ValueError:
            expected = ""
        if expected != key:
            self.verifier.note_rejected(Rejected(env.node, "misrouted", repr(msg.topic)), key)
            return
        self.received += 1
        self._dispatch(msg)

    def _dispatch(self, msg: Message) -> None:
        """Call the handlers the message is addressed to, each isolated from the others."""
        with self._lock:
            eps = self._subs.get(msg.topic)
            targets = (
                [(ep, h) for ep, h in eps.items()
                 if (msg.receiver is None or msg.receiver in (ep, node_of(ep)))
                 and not (msg.topic == LIVELINESS_TOPIC and ep in self._presence_pending)]
                if eps else []
            )
        for ep, h in targets:
            with self._lock:
                # the endpoint may have unsubscribed during an earlier handler
                still = self._subs.get(msg.topic, {}).get(ep) is h
            if not still:
                continue
            try:
                h(msg)
            except Exception:
                self.handler_errors += 1
                log.exception("%s: handler of %s failed on %s %s", self.node, ep,
                              msg.performative.value, msg.topic)

    # presence

    def _on_token_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        alive = sample.kind == zenoh.SampleKind.PUT
        self._post(lambda: self._on_token(key, alive))

    def _on_token(self, key: str, alive: bool) -> None:
        rest = key.removeprefix(f"{self.prefix}/alive/").split("/")
        if len(rest) != 3 or not self.verifier.check_tag(f"{self.mission}/{rest[0]}/{rest[1]}",
                                                          rest[2]):
            if alive:
                self.verifier.note_rejected(
                    Rejected(rest[0] if rest else "unknown", "bad liveliness token"), key
                )
            return
        node, boot, _ = rest
        with self._lock:
            boots = self._boots.get(node)
            changed = False
            if alive:
                if boots is None:
                    self._boots[node] = {boot}
                    changed = True
                else:
                    boots.add(boot)
            elif boots is not None and boot in boots:
                boots.discard(boot)
                if not boots:
                    del self._boots[node]
                    changed = True
        if changed:
            log.info("%s: %s %s", self.node, node, "appeared" if alive else "disappeared")
            self._dispatch(liveliness_message(node, alive, self.now()))

    def _replay_presence(self, endpoint: str, handler: Handler) -> None:
        with self._lock:
            if self._subs.get(LIVELINESS_TOPIC, {}).get(endpoint) is not handler:
                return  # unsubscribed or replaced meanwhile (the new handler has its own replay)
            self._presence_pending.discard(endpoint)
            nodes = sorted(self._boots)
        for node in nodes:
            with self._lock:
                if self._subs.get(LIVELINESS_TOPIC, {}).get(endpoint) is not handler:
                    return
            try:
                handler(liveliness_message(node, True, self.now()))
            except Exception:
                self.handler_errors += 1
                log.exception("%s: presence handler of %s failed", self.node, endpoint)

    # epoch agreement

    def _epoch_message(self) -> Message:
        return Message(Performative.INFORM, self.node, "epoch", {"epoch": self.epoch})

    def _on_query(self, query: zenoh.Query) -> None:
        with contextlib.suppress(Exception):
            frame = self._signer.seal(self._epoch_message())
            query.reply(f"{self.prefix}/epoch/{self.node}", frame)

    def _agree_epoch(self) -> float:
        """The earliest epoch any running team member reports, else now."""
        assert self._session is not None
        found: list[float] = []
        try:
            replies = self._session.get(
                f"{self.prefix}/epoch/*",
                target=zenoh.QueryTarget.ALL,
                timeout=self._epoch_timeout,
            )
            deadline = time.monotonic() + self._epoch_timeout + 1.0
            for reply in replies:
                ok = reply.ok
                if ok is not None:
                    env = self.verifier.verify(ok.payload.to_bytes(), where=str(ok.key_expr))
                    value = env.msg.content.get("epoch") if env is not None else None
                    if isinstance(value, int | float) and value > 0:
                        found.append(float(value))
                if time.monotonic() > deadline:
                    break
        except zenoh.ZError as e:
            log.warning("%s: epoch query failed: %s", self.node, e)
        if found:
            log.info("%s: adopting the team's mission epoch", self.node)
            return min(found)
        return time.time()
