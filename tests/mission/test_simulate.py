"""The simulated runner: its knowledge-base folder is new or empty, never another run's emptied;
and it ends every run: at the time limit whatever the agents do, and earlier, with a verdict,
when the event heap or the event rate passes its budget (issue 13, item 1)."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import pytest

from bnmrta.core.domain import NetworkSpec
from bnmrta.errors import InputError
from bnmrta.kb import MEMORY
from bnmrta.mission.simulate import EventBudget, run_bounded, run_mission
from bnmrta.runtime.sim import SimRuntime
from tests.mission.conftest import mission


def test_a_kb_folder_holding_knowledge_bases_is_refused_not_emptied(tmp_path: Path) -> None:
    kb = tmp_path / "kb"
    result = run_mission(mission("ch8_distributed"), seed=0, kb_dir=kb)
    assert result.success and result.kb_dir == kb
    before = {p.name: p.read_bytes() for p in kb.iterdir()}
    assert "R3.sqlite" in before
    with pytest.raises(InputError) as e:
        run_mission(mission("ch8_distributed"), seed=1, kb_dir=kb)
    assert str(e.value) == (f"{kb}: kb_dir: is not empty: a run writes its knowledge bases "
                            "into a new or empty folder")
    assert {p.name: p.read_bytes() for p in kb.iterdir()} == before


def test_a_zero_delay_loop_is_stopped_by_the_rate_bound() -> None:
    """An agent that answers itself at zero delay freezes the simulated clock: without the
    bound `run` never returns (the time limit is never reached)."""
    rt = SimRuntime()

    def spin() -> None:
        rt.call_later(0.0, spin)
    rt.call_later(2.25, spin)
    verdict = run_bounded(rt, 3600.0, EventBudget(max_queued=10_000, max_rate=5_000),
                          lambda now: None)
    assert verdict == ("event storm: more than 5000 events within one simulated second "
                       "(at t=2.25 s)")
    assert rt.now() == 2.25
    assert 5_000 < rt.events_run <= 5_002


def test_a_fan_out_storm_is_stopped_by_the_heap_bound_with_bounded_memory() -> None:
    """Every event schedules two more, 1 ms later: the heap doubles every millisecond. The
    run ends once 20,000 events are queued, having allocated a bounded amount of memory."""
    rt = SimRuntime()

    def fan() -> None:
        rt.call_later(0.001, fan)
        rt.call_later(0.001, fan)
    rt.call_later(0.0, fan)
    tracemalloc.start()
    try:
        verdict = run_bounded(rt, 3600.0, EventBudget(max_queued=20_000, max_rate=10**9),
                              lambda now: None)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert verdict is not None and verdict.startswith("event storm: more than 20000 events "
                                                      "queued")
    assert 20_000 < rt.queued <= 20_002
    assert peak < 20 * 2**20           # ~200 bytes per queued timer and its closure


def test_the_time_limit_stops_a_run_and_ordinary_runs_stay_within_the_budget() -> None:
    rt = SimRuntime()

    def tick() -> None:
        rt.call_later(0.01, tick)
    rt.call_later(0.0, tick)
    assert run_bounded(rt, 30.0, EventBudget.for_team(6), lambda now: None) is None
    assert rt.now() == 30.0
    assert 2_990 <= rt.events_run <= 3_002


def test_duplicated_messages_no_longer_freeze_search_and_rescue() -> None:
    """Reproduces item 1: Chapter 9's mission with `network: {duplicate: 0.2}`, seed 0, froze
    at 41.8 s: two members of Task 5 that had both finished answered each other's arrival
    messages forever, and every duplicate started another chain (with the budget alone, the
    run ends in an event storm instead of completing)."""
    m = mission("ch9_search_and_rescue")
    m = m.model_copy(update={"network": NetworkSpec(duplicate=0.2)})
    r = run_mission(m, seed=0)
    assert r.success, r.verdict
    assert r.violations == []
    assert r.network["duplicated"] > 100
    assert r.end_time < 60.0
    assert r.events_run < 20_000     # the clean run takes about 9,500


def test_a_storm_ends_the_mission_with_its_verdict() -> None:
    """A budget below what the mission needs ends it there, with the storm as its verdict."""
    r = run_mission(mission("ch8_distributed"), budget=EventBudget(max_queued=10**6,
                                                                   max_rate=150))
    assert not r.success
    assert r.verdict.startswith("event storm: more than 150 events within one simulated "
                                "second")
    assert r.end_time < 1.0


def test_a_finished_run_is_freed_without_the_cyclic_collector() -> None:
    """run_mission closes its runtime and world: what the run made is freed by reference
    counting when dropped, so the cyclic collector finds (almost) nothing after it. Without
    the close, a Chapter 8 run leaves thousands of objects in cycles."""
    import gc

    m = mission("ch8_distributed")
    gc.collect()
    gc.disable()
    try:
        run_mission(m, seed=0, kb_dir=MEMORY)
        left = gc.collect()
    finally:
        gc.enable()
    assert left == 0, left
