"""A discrete-event simulated runtime: one agenda of timed events, a simulated clock, a lossy
network.

Nothing sleeps: `run` pops the next event and jumps the clock to it, so a mission runs as fast as
the processor allows. Real time is a small variant (SimPy's `RealtimeEnvironment`): `run_paced`
runs the same events in the same order, sleeping until each one's time divided by a speed, and
takes work from other threads (`call_soon`, e.g. a web server's request) at the simulated time
of the wall clock; it calls a frame callback at a fixed wall-clock rate (a viewer's update).
Every random choice (loss, jitter, duplication) comes from one seeded
`random.Random`, and events at equal times run in the order they were scheduled, so a run is a
pure function of its seed.

The network applies only between nodes: agents of the same robot talk over its local bus, which
neither loses nor delays (it still goes through the agenda, so a handler never runs inside
`publish`), and delivers a local topic's message as sent, without the runtime's id and time
(nothing reads them). Between nodes a copy is lost with probability `drop`; delivered copies
take `delay + U(0, jitter)` seconds; with probability `duplicate` a second copy follows.

A mission runs thousands of events a simulated minute, most of them periodic timers and local
messages, so the loop is kept lean: a delivery is an entry of its own on the agenda, on a timer
shared by all deliveries (none is cancelled), which the loop hands to `_deliver` without a
callback object per message; a cancelled entry is dropped as it is popped. The agenda
(`bnmrta.runtime.agenda`) keeps the events due at one time in a first-in, first-out bucket,
so the many events due now (local messages) are queued and taken without a heap's
comparisons.
"""

from __future__ import annotations

import math
import random
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from mypy_extensions import mypyc_attr

from bnmrta.core.domain import NetworkSpec
from bnmrta.runtime.agenda import Agenda
from bnmrta.runtime.base import Handler, Message, node_of


class SimTimer:
    """A scheduled callback; `cancel` makes the run loop skip it."""

    __slots__ = ("cancelled", "when")

    def __init__(self, when: float) -> None:
        self.when = when
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True


#: the timer of every message delivery (none is ever cancelled): an agenda entry on it is
#: `(when, _LIVE, node, message)`; every other is `(when, timer, callback)`
_LIVE = SimTimer(0.0)


@dataclass
class NetworkStats:
    """What the simulated network did, for reports and tests."""

    sent: int = 0
    delivered: int = 0
    dropped: int = 0
    duplicated: int = 0
    local: int = 0


@mypyc_attr(allow_interpreted_subclasses=True)
class SimRuntime:
    """The `Runtime` of a simulated mission (see the module docstring)."""

    def __init__(self, network: NetworkSpec | None = None, seed: int = 0) -> None:
        self.network = network or NetworkSpec()
        self.rng = random.Random(seed)
        self._now = 0.0
        # timers' and deliveries' entries (see `_LIVE`)
        self._agenda = Agenda()
        # topic -> node -> endpoint -> handler (insertion-ordered, so delivery order is fixed)
        self._subs: dict[str, dict[str, dict[str, Handler]]] = {}
        self._by_endpoint: dict[str, set[str]] = {}
        self._msg_seq = 0
        self._down: set[str] = set()
        self.stats = NetworkStats()
        self.events_run = 0
        self._inbox: deque[Callable[[], None]] = deque()
        self._wake = threading.Condition()

    # ------------------------------------------------------------------ Runtime protocol
    def now(self) -> float:
        return self._now

    def call_later(self, delay: float, callback: Callable[[], None]) -> SimTimer:
        when = self._now + (delay if delay.__class__ is float and delay > 0.0
                            else max(0.0, float(delay)))
        timer = SimTimer(when)
        self._agenda.push((when, timer, callback))
        return timer

    def subscribe(self, endpoint: str, topic: str, handler: Handler) -> None:
        self._subs.setdefault(topic, {}).setdefault(node_of(endpoint), {})[endpoint] = handler
        self._by_endpoint.setdefault(endpoint, set()).add(topic)

    def unsubscribe(self, endpoint: str) -> None:
        node = node_of(endpoint)
        for topic in self._by_endpoint.pop(endpoint, set()):
            by_node = self._subs.get(topic, {})
            eps = by_node.get(node)
            if eps is not None:
                eps.pop(endpoint, None)
                if not eps:
                    del by_node[node]

    def publish(self, msg: Message) -> None:
        self._msg_seq += 1
        src = msg.sender.partition("/")[0]          # node_of, inlined (a hot path)
        if src in self._down:
            return
        by_node = self._subs.get(msg.topic)
        if not by_node:
            return
        receiver = msg.receiver
        if receiver is not None:
            dst = receiver.partition("/")[0]
            if dst == src and msg.topic.startswith("local/"):
                # the local bus (most messages): delivered as sent, at once, in order; the
                # runtime's id and time are not stamped on it, as nothing reads those of a
                # local topic's message (the exchange agent's dedup reads the ids of network
                # topics' messages, a node's messages to itself included)
                if dst in by_node:
                    self.stats.local += 1
                    self._schedule_delivery(0.0, dst, msg)
                return
            targets = [dst] if dst in by_node else []
        else:
            targets = list(by_node)
        msg = msg.stamped(f"m{self._msg_seq}", self._now)
        stats = self.stats
        for node in targets:
            if node == src:
                stats.local += 1
                self._schedule_delivery(0.0, node, msg)
                continue
            stats.sent += 1
            net = self.network
            if net.drop > 0.0 and self.rng.random() < net.drop:
                stats.dropped += 1
                continue
            self._schedule_delivery(self._latency(), node, msg)
            if net.duplicate > 0.0 and self.rng.random() < net.duplicate:
                stats.duplicated += 1
                self._schedule_delivery(self._latency(), node, msg)

    # ------------------------------------------------------------------ simulation control
    def _latency(self) -> float:
        net = self.network
        return net.delay + (self.rng.uniform(0.0, net.jitter) if net.jitter > 0.0 else 0.0)

    def _schedule_delivery(self, delay: float, node: str, msg: Message) -> None:
        # a delivery is never cancelled: it shares one timer that never is, and its entry
        # carries what `_deliver` needs (no timer object or callback per message)
        self._agenda.push((self._now + (delay if delay > 0.0 else 0.0), _LIVE, node, msg))

    def _deliver(self, node: str, msg: Message) -> None:
        if node in self._down:
            return
        by_node = self._subs.get(msg.topic)
        eps = by_node.get(node) if by_node is not None else None
        if not eps:
            return
        self.stats.delivered += 1
        receiver = msg.receiver
        if len(eps) == 1:        # the common case: one endpoint of the node subscribed
            for endpoint, handler in eps.items():
                if receiver is None or receiver in (endpoint, node):
                    handler(msg)
            return
        for endpoint, handler in list(eps.items()):
            # (the endpoint may have unsubscribed during an earlier handler)
            if (receiver is None or receiver in (endpoint, node)) and \
                    eps.get(endpoint) is handler:
                handler(msg)

    def close(self) -> None:
        """Drop every pending event and subscription (a run that ended). Why: the pending
        timers and the handlers hold the agents, which hold the runtime, so a finished
        mission is a web of cycles that only the cyclic collector frees, by visiting every
        object the mission made. Without them reference counting frees it as soon as it is
        dropped. Nothing runs after this, and `call_soon` only queues."""
        self._agenda.clear()
        self._subs.clear()
        self._by_endpoint.clear()

    def set_node_down(self, node: str, down: bool = True) -> None:
        """Cut a node off the network (its computer died): nothing in or out."""
        if down:
            self._down.add(node)
        else:
            self._down.discard(node)

    def pending(self) -> int:
        return sum(1 for e in self._agenda if not e[1].cancelled)

    @property
    def queued(self) -> int:
        """Entries on the agenda, cancelled ones included (what it holds in memory)."""
        return len(self._agenda)

    def step(self) -> bool:
        """Run the next event; False when none is left."""
        agenda = self._agenda
        while agenda:
            entry = agenda.pop()
            timer = entry[1]
            if timer.cancelled:
                continue
            self._now = entry[0]
            self.events_run += 1
            if timer is _LIVE:
                self._deliver(entry[2], entry[3])
            else:
                entry[2]()
            return True
        return False

    def run(self, until: float | None = None, stop: Callable[[], bool] | None = None,
            max_events: int | None = None) -> float:
        """Run events until none is left, the clock would pass `until`, `stop()` is true, or
        `max_events` ran. Returns the clock. (`stop` is asked before every event that runs;
        a cancelled entry is dropped without asking, as nothing changed since.)"""
        n = 0
        agenda = self._agenda
        limit = math.inf if until is None else until
        cap = sys.maxsize if max_events is None else max_events
        while agenda:
            if stop is not None and stop():
                break
            if n >= cap:
                break
            entry = agenda.pop_due(limit)
            while entry is not None and entry[1].cancelled:
                entry = agenda.pop_due(limit)
            if entry is None:                       # none left by `limit`: the clock's there
                if agenda:
                    self._now = limit
                break
            self._now = entry[0]
            self.events_run += 1
            n += 1
            if entry[1] is _LIVE:
                self._deliver(entry[2], entry[3])
            else:
                entry[2]()
        if not agenda and until is not None and self._now < until:
            self._now = until                       # nothing left: the clock runs on
        return self._now

    def run_bounded(self, limit: float, max_rate: int, max_queued: int,
                    done: Callable[[float], str | None],
                    run: Callable[[Callable[[], bool]], object] | None = None) -> str | None:
        """Run until `done(now)` gives a verdict, the clock reaches `limit` (None), more than
        `max_rate` events run within one simulated second or more than `max_queued` are
        queued (an "event storm" verdict saying which and when). `run(stop)` runs the loop
        (default `run(until=limit, stop=stop)`; a paced one). The checks run before every
        event, so they read the clock and the agenda directly (one call an event, not four)."""
        verdict: str | None = None
        # the simulated second counted (its end: the clock never runs backwards, so the
        # second changes exactly when the clock reaches its end) and the events run before it
        second_ends, before = -math.inf, self.events_run
        agenda = self._agenda

        def stop() -> bool:
            nonlocal verdict, second_ends, before
            now = self._now
            verdict = done(now)
            if verdict is not None:
                return True
            if now >= second_ends:
                second_ends, before = math.floor(now) + 1.0, self.events_run
                return False
            if self.events_run - before > max_rate:
                verdict = (f"event storm: more than {max_rate} events within one simulated "
                           f"second (at t={now:.2f} s)")
                return True
            if len(agenda) > max_queued:
                verdict = (f"event storm: more than {max_queued} events queued "
                           f"(at t={now:.2f} s)")
                return True
            return False
        if run is None:
            self.run(until=limit, stop=stop)
        else:
            run(stop)
        return verdict

    # ------------------------------------------------------------------ real time
    def call_soon(self, callback: Callable[[], None]) -> None:
        """Run `callback` on the loop's thread at the next step of `run_paced`, at the simulated
        time the wall clock has reached (from any thread: how a web server injects a request)."""
        with self._wake:
            self._inbox.append(callback)
            self._wake.notify()

    def run_paced(self, speed: float, until: float | None = None,
                  stop: Callable[[], bool] | None = None, *,
                  on_frame: Callable[[], None] | None = None, frame: float = 0.1,
                  clock: Callable[[], float] = time.monotonic) -> float:
        """`run`, with the simulated clock following the wall clock: an event at simulated time
        `t` runs no earlier than `(t - t0) / speed` wall seconds after the start (late events
        run at once, in order; nothing is skipped). Between events the clock advances with the
        wall clock, so work from `call_soon` runs at the time it arrived. `on_frame` is called
        every `frame` wall seconds (and once at the end). Same events, same order, same result
        as `run` when nothing is injected. Returns the clock.

        >>> rt = SimRuntime()
        >>> seen = []
        >>> _ = rt.call_later(0.5, lambda: seen.append(rt.now()))
        >>> rt.run_paced(speed=50.0, until=1.0), seen
        (1.0, [0.5])
        """
        if not speed > 0:
            raise ValueError(f"speed {speed!r}: simulated seconds per wall second, > 0")
        wall0, t0 = clock(), self._now
        next_frame = wall0 + frame
        try:
            while True:
                self._run_inbox(min(t0 + (clock() - wall0) * speed, self._next_time(until)))
                if stop is not None and stop():
                    break
                if self._peek_time() == float("inf"):    # nothing left: as `run` ends
                    if until is not None and self._now < until:
                        self._now = until
                    break
                when = self._next_time(until)
                now_wall = clock()
                if on_frame is not None and now_wall >= next_frame:
                    self._now = max(self._now, min(t0 + (now_wall - wall0) * speed, when))
                    on_frame()
                    next_frame = max(next_frame + frame, now_wall)
                    continue
                due = wall0 + (when - t0) / speed
                if now_wall < due:
                    wake = min(due, next_frame) if on_frame is not None else due
                    with self._wake:
                        if not self._inbox:
                            self._wake.wait(max(0.0, wake - now_wall))
                    continue
                if until is not None and self._peek_time() > until:
                    self._now = until
                    break
                self.step()
        finally:
            if on_frame is not None:
                on_frame()
        return self._now

    def _peek_time(self) -> float:
        """The time of the next event that is not cancelled (inf when none)."""
        agenda = self._agenda
        entry = agenda.peek()
        while entry is not None and entry[1].cancelled:
            agenda.pop()
            entry = agenda.peek()
        return float("inf") if entry is None else entry[0]

    def _next_time(self, until: float | None) -> float:
        """When the paced loop must act next: the next event, or `until` before it."""
        t = self._peek_time()
        return t if until is None else min(t, until)

    def _run_inbox(self, at: float) -> None:
        """Run what other threads handed over, at simulated time `at` (never backwards)."""
        while self._inbox:
            with self._wake:
                cb = self._inbox.popleft()
            self._now = max(self._now, at)
            self.events_run += 1
            cb()
