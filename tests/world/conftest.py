"""A tiny discrete-event loop with the two `Runtime` calls the world uses: now() and call_later().

The simulated runtime (`bnmrta.runtime.sim`) is written elsewhere; the world's tests need only a
clock that jumps from timer to timer, in time order and, at equal times, in the order set.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = ROOT / "missions"
FIXTURES = ROOT / "tests" / "fixtures" / "thesis_rates"


class Handle:
    def __init__(self) -> None:
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True


class Loop:
    """now() and call_later(); run() until no timers are left or `until` is reached."""

    def __init__(self) -> None:
        self.t = 0.0
        self._q: list[tuple[float, int, Handle, Callable[[], None]]] = []
        self._seq = itertools.count()

    def now(self) -> float:
        return self.t

    def call_later(self, delay: float, callback: Callable[[], None]) -> Handle:
        assert delay >= 0.0, delay
        h = Handle()
        heapq.heappush(self._q, (self.t + delay, next(self._seq), h, callback))
        return h

    def run(self, until: float = float("inf")) -> None:
        while self._q and self._q[0][0] <= until:
            t, _, h, cb = heapq.heappop(self._q)
            if h.cancelled:
                continue
            self.t = t
            cb()
        if until != float("inf"):
            self.t = max(self.t, until)


@pytest.fixture
def loop() -> Loop:
    return Loop()
