"""The pending events of a simulated run: earliest first, events due at the same time in the
order they were scheduled.

A binary heap of `(time, sequence number, ...)` tuples gives that order too, but it compares
whole tuples at every step of a push or a pop, and most events of a simulated mission are due
at a time that other events share: a message sent with no delay is due now, and the robots'
periodic timers fall on the same instants. So the agenda keeps one first-in, first-out bucket
per distinct time and a heap of those times (plain floats, compared at C speed). An event
due at the earliest time, the commonest case, goes to the front bucket without a look-up.

An entry is any tuple whose first item is its time (simulated seconds), as `SimRuntime`
makes them.

>>> a = Agenda()
>>> for entry in [(2.0, "c"), (1.0, "a"), (2.0, "d"), (1.0, "b")]:
...     a.push(entry)
>>> len(a), a.peek()
(4, (1.0, 'a'))
>>> [a.pop()[1] for _ in range(len(a))]
['a', 'b', 'c', 'd']
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterator
from typing import Any

Entry = tuple[Any, ...]


class _Bucket:
    """The entries due at one time, in the order they were pushed (`head`: the next one)."""

    __slots__ = ("entries", "head")

    def __init__(self, entry: Entry) -> None:
        self.entries: list[Entry] = [entry]
        self.head = 0


class Agenda:
    """Entries ordered by time, ties first in first out (see the module docstring)."""

    __slots__ = ("_at", "_front", "_front_time", "_size", "_times")

    def __init__(self) -> None:
        #: the heap of the times that have a bucket, and the buckets by time
        self._times: list[float] = []
        self._at: dict[float, _Bucket] = {}
        #: the earliest bucket and its time (None and infinity when the agenda is empty)
        self._front: _Bucket | None = None
        self._front_time = math.inf
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def push(self, entry: Entry) -> None:
        """Add `entry`, due at `entry[0]`: after every entry due at that time already."""
        when: float = entry[0]
        self._size += 1
        front = self._front
        if front is not None and when == self._front_time:
            front.entries.append(entry)
            return
        bucket = self._at.get(when)
        if bucket is not None:
            bucket.entries.append(entry)
            return
        bucket = self._at[when] = _Bucket(entry)
        heapq.heappush(self._times, when)
        if front is None or when < self._front_time:
            self._front, self._front_time = bucket, when

    def peek(self) -> Entry | None:
        """The entry `pop` would give (None when the agenda is empty)."""
        front = self._front
        return None if front is None else front.entries[front.head]

    def pop(self) -> Entry:
        """Remove and return the earliest entry (IndexError when the agenda is empty)."""
        entry = self.pop_due(math.inf)
        if entry is None:
            raise IndexError("pop from an empty agenda")
        return entry

    def pop_due(self, limit: float) -> Entry | None:
        """Remove and return the earliest entry if it is due by `limit`; None (and nothing
        removed) when it is due later or the agenda is empty. (A run loop's one call an
        event.)"""
        front = self._front
        if front is None or self._front_time > limit:
            return None
        entry = front.entries[front.head]
        front.head += 1
        self._size -= 1
        if front.head == len(front.entries):
            self._drop_front()
        return entry

    def _drop_front(self) -> None:
        """The front bucket is used up: the next time's becomes the front."""
        heapq.heappop(self._times)
        del self._at[self._front_time]
        if self._times:
            when = self._times[0]
            self._front, self._front_time = self._at[when], when
        else:
            self._front, self._front_time = None, math.inf

    def clear(self) -> None:
        self._times.clear()
        self._at.clear()
        self._front, self._front_time, self._size = None, math.inf, 0

    def __iter__(self) -> Iterator[Entry]:
        """Every entry, in no particular order."""
        for bucket in self._at.values():
            yield from bucket.entries[bucket.head:]
