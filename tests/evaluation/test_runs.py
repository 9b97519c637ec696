"""A campaign worker's run of one mission: the collector's policy around it."""

from __future__ import annotations

import gc
import weakref

import pytest

from bnmrta.core.tables import expert_tables
from bnmrta.evaluation.families import generate
from bnmrta.evaluation.runs import Runaway, collected_after, run_policy


class _Cycle:
    def __init__(self) -> None:
        self.me = self


def test_a_run_leaves_the_collectors_thresholds_as_they_were_and_its_cycles_freed() -> None:
    before = gc.get_threshold()
    with collected_after(20_000):
        assert gc.get_threshold() == (20_000, *before[1:])
        probe = _Cycle()
        alive = weakref.ref(probe)
        del probe
    assert gc.get_threshold() == before
    assert alive() is None          # the cycle made during the run was collected after it


def test_the_thresholds_come_back_when_the_run_raises() -> None:
    before = gc.get_threshold()
    m = generate("search_rescue", 2)
    with pytest.raises(Runaway):
        run_policy(m, expert_tables(), max_processes=1)
    assert gc.get_threshold() == before


def test_a_deeper_threshold_than_the_runs_is_kept() -> None:
    before = gc.get_threshold()
    try:
        gc.set_threshold(90_000, *before[1:])
        with collected_after(20_000):
            assert gc.get_threshold()[0] == 90_000
    finally:
        gc.set_threshold(*before)


def test_runs_on_several_threads_restore_the_thresholds_when_the_last_ends() -> None:
    import threading

    before = gc.get_threshold()
    inside = threading.Event()
    leave = threading.Event()

    def run() -> None:
        with collected_after(20_000):
            inside.set()
            leave.wait(5.0)

    other = threading.Thread(target=run)
    with collected_after(30_000):
        other.start()
        assert inside.wait(5.0)
        assert gc.get_threshold()[0] == 30_000
    assert gc.get_threshold()[0] == 30_000      # the other run is still under way
    leave.set()
    other.join(5.0)
    assert gc.get_threshold() == before
