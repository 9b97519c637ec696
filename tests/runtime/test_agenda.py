"""The agenda gives entries in the order a heap of (time, sequence number) gives them."""

from __future__ import annotations

import heapq
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bnmrta.runtime.agenda import Agenda

#: few distinct times, so that many entries share one (the case the buckets are for), with
#: both zeros (equal, so one time) and infinity
TIMES = st.sampled_from([0.0, -0.0, 0.25, 0.5, 1.0, 1.0 + 1e-12, 7.5, math.inf])
#: a push (a time) or a pop (None)
STEPS = st.lists(st.one_of(TIMES, st.none()), max_size=300)


@settings(max_examples=300, deadline=None)
@given(STEPS)
def test_same_order_as_a_heap_of_time_and_sequence(steps: list[float | None]) -> None:
    agenda, heap = Agenda(), []
    popped, want = [], []
    for seq, step in enumerate(steps):
        if step is None:
            if heap:
                assert agenda.peek() == heap[0][2]
                popped.append(agenda.pop())
                want.append(heapq.heappop(heap)[2])
            else:
                assert agenda.peek() is None
                with pytest.raises(IndexError):
                    agenda.pop()
        else:
            entry = (step, f"e{seq}")
            agenda.push(entry)
            heapq.heappush(heap, (step, seq, entry))
        assert len(agenda) == len(heap)
        assert sorted(agenda, key=lambda e: e[1]) == sorted((e for _, _, e in heap),
                                                             key=lambda e: e[1])
    while heap:
        popped.append(agenda.pop())
        want.append(heapq.heappop(heap)[2])
    assert popped == want
    assert len(agenda) == 0 and agenda.peek() is None


def test_a_push_at_the_front_time_after_its_bucket_emptied() -> None:
    """An event scheduled for now, once every other event due now has run, runs next."""
    agenda = Agenda()
    agenda.push((1.0, "a"))
    agenda.push((2.0, "b"))
    assert agenda.pop() == (1.0, "a")
    agenda.push((1.0, "c"))
    agenda.push((1.5, "d"))
    assert [agenda.pop()[1] for _ in range(3)] == ["c", "d", "b"]


def test_clear_empties_it() -> None:
    agenda = Agenda()
    for t in (3.0, 1.0, 1.0):
        agenda.push((t, "x"))
    agenda.clear()
    assert len(agenda) == 0 and agenda.peek() is None and list(agenda) == []
    agenda.push((5.0, "y"))
    assert agenda.pop() == (5.0, "y")
