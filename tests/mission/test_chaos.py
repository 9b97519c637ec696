"""The chaos suite in CI (issue 13): random networks, crashes and faults over the shipped and
generated missions, every run checked (`bnmrta.mission.chaos`). `bench/chaos.py --runs N` is
the same campaign at full size; docs/reliability.md has its results."""

from __future__ import annotations

import random
import resource
import warnings

import pytest

from bnmrta.core.domain import Box, Fault, Mission
from bnmrta.mission import chaos, run_mission
from bnmrta.mission.generate import random_mission

from .conftest import MISSIONS, mission

#: runs in CI (one campaign seed), every TRACE-th with its memory traced (tracing is ~3x slower)
RUNS, TRACE = 64, 8
pytestmark = pytest.mark.timeout(400)


def shipped() -> list[Mission]:
    return [mission(p.stem) for p in sorted(MISSIONS.glob("*.yaml"))]


def test_a_chaos_campaign_breaks_nothing() -> None:
    """64 random scenarios (campaign seed 13): every run ends by its time limit outside an event
    storm, within bounded memory, keeps the invariants, and does every task it can still do."""
    rng = random.Random(13)
    base = shipped()
    outcomes = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(RUNS):
            outcomes.append(chaos.run(chaos.draw(rng, base), memory=i % TRACE == 0))
    s = chaos.summary(outcomes)
    failed = [f"{o.scenario.label}: {o.problems}" for o in s["failed"]]
    assert failed == [], "\n".join(failed)
    # the campaign covered what it should
    assert s["kinds"] == ["centralized", "decentralized", "distributed"]
    assert {"crash", "obstacle", "robot_failure"} <= set(s["faults"])
    assert {"duplicate", "heavy", "delay", "drop"} <= set(s["networks"])
    assert s["traced"] == RUNS // TRACE and s["worst_peak"] < chaos.MEMORY_LIMIT
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss < 2 * 2**20   # KiB: < 2 GiB


def test_generated_missions_can_be_done_in_a_clean_run() -> None:
    """The generator's promise (every task can be done by the team as drawn), on 30 seeds."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for seed in range(30):
            r = run_mission(random_mission(seed))
            assert r.success and r.violations == [], (seed, r.verdict)


def test_the_oracle_owes_what_can_be_done_and_only_that() -> None:
    """A run cut short owes its released tasks (not those released later); a task whose able
    robots all died, or whose point is inside an obstacle, is not owed."""
    m = mission("ch8_distributed")
    cut = run_mission(m, until=2.0)
    assert chaos.owed(cut) == ["T1", "T3"]
    arms = [r.id for r in m.robots if "arm" in r.skills]
    dead = m.model_copy(update={"faults": tuple(Fault(at=1.0, kind="crash", robot=rid)
                                                for rid in arms)})
    r = run_mission(dead, stall_limit=60.0)
    assert "T3" not in r.completed and "T3" not in chaos.owed(r)
    assert {"T1", "T2"} <= set(r.completed)
    walled = m.model_copy(update={"faults": (Fault(at=1.0, kind="obstacle", obstacle=Box(
        min=(18.0, 18.0), max=(22.0, 22.0), known=False)),)})
    r = run_mission(walled, stall_limit=60.0)
    assert "T1" not in r.completed and "T1" not in chaos.owed(r)      # its point is inside


def test_a_target_dropped_on_the_way_is_not_owed() -> None:
    """Chapter 9's Task 2 carries a target from (20, 35) to (2, 35): its carrier's computer
    dies halfway, the target lies where it fell, and nobody can do Task 2 any more."""
    m = mission("ch9_search_and_rescue")
    clean = run_mission(m)
    picked = next(e for e in clean.events if e["kind"] == "target_picked"
                  and e["target"] == "T1")      # T2's target is the one found at T1's point
    crash = m.model_copy(update={"faults": (
        Fault(at=round(picked["t"] + 3.0, 2), kind="crash", robot=picked["robot"]),)})
    r = run_mission(crash, stall_limit=60.0)
    dropped = [e for e in r.events if e["kind"] == "target_dropped"]
    assert dropped and "T2" not in r.completed
    assert "T2" not in chaos.owed(r)
