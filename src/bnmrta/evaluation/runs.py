"""One unit of a campaign: one generated mission run under every policy, as table rows.

This is what a campaign worker executes. The mission is generated once from the unit's family,
parameters and seed; each policy runs it with the same seed (so the same world: common random
numbers), its own allocator and rate model and its table set. A policy whose run raises is a row
with the error, never a missing row. Rows are plain dicts (`MISSION_COLUMNS`, `ATTEMPT_COLUMNS`)
that `bnmrta.evaluation.results` writes as Parquet.

>>> from bnmrta.core.tables import expert_tables
>>> from bnmrta.evaluation.campaign import Cell, PolicySpec
>>> unit = Unit(Cell("search_rescue", "search_rescue", (("robots", 3), ("sites", 1))), 2)
>>> rows = run_unit(unit, [PolicySpec(rates="cost")], {"expert": expert_tables()}, ["expert"],
...                 "doc", {})
>>> [(r["policy"], r["success"], r["tasks"]) for r in rows.missions]
[('exact/cost', True, 3)]
"""

from __future__ import annotations

import gc
import json
import math
import threading
import time
import traceback
import warnings
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from bnmrta.core.domain import Mission
from bnmrta.core.tables import TableSet
from bnmrta.evaluation.campaign import PolicySpec, Unit, unit_mission
from bnmrta.kb import MEMORY
from bnmrta.mission.result import MissionResult, MrtaProcess
from bnmrta.mission.simulate import run_mission

#: One row per mission and policy.
MISSION_COLUMNS: tuple[str, ...] = (
    "campaign", "cell", "family", "params", "seed", "policy", "allocation", "rates", "tables",
    "success", "verdict", "tasks", "released", "completed", "end_time", "makespan",
    "distance", "mrta_processes", "reallocations", "task_failures", "robot_failures",
    "attempts", "events", "wall_seconds", "error")
#: One row per attempt a robot made at a task.
ATTEMPT_COLUMNS: tuple[str, ...] = (
    "campaign", "cell", "family", "seed", "policy", "rates", "tables", "robot", "task",
    "skills_needed", "started", "ended", "predicted", "p_success", "a", "b", "d", "e",
    "skills", "conditions", "outcome", "true_outcome", "cause", "true_conditions")


@dataclass(frozen=True)
class UnitResult:
    """The rows of one unit (only the policies it was asked to run)."""

    missions: list[dict[str, Any]]
    attempts: list[dict[str, Any]]


class Runaway(Exception):
    """A run that passed the campaign's budget of MRTA processes (a livelock: the same task
    failing and re-awarded again and again) is stopped and recorded as a failed mission."""


class _Budget:
    """Counts a run's MRTA processes (raising `Runaway` past the limit) and keeps what a
    stopped run's row can still say: the tasks completed, the robots failed, the last time."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.processes = 0
        self.completed: set[str] = set()
        self.robot_failures = 0
        self.t = 0.0

    def __call__(self, event: Mapping[str, Any]) -> None:
        kind = event["kind"]
        self.t = max(self.t, float(event.get("t", 0.0)))
        if kind == "task_completed":
            self.completed.add(str(event["task"]))
        elif kind == "robot_failed_detected":
            self.robot_failures += 1
        elif kind == "allocation":
            self.processes += 1
            if self.processes > self.limit:
                raise Runaway(f"stopped after {self.limit} MRTA processes (a re-allocation "
                              "livelock)", self)


def run_unit(unit: Unit, policies: Sequence[PolicySpec], tables: Mapping[str, TableSet],
             table_refs: Sequence[str], campaign: str, world: Mapping[str, Any],
             stall_limit: float = 120.0, max_processes: int = 500) -> UnitResult:
    """Run the unit's mission under each policy (`table_refs[i]` keys policy i's table set).

    A run is stopped once it passes `max_processes` MRTA processes (a failed mission, verdict
    saying so), or after `stall_limit` seconds of mission time without progress."""
    warnings.simplefilter("ignore")
    missions: list[dict[str, Any]] = []
    attempts: list[dict[str, Any]] = []
    try:
        mission: Mission | None = unit_mission(unit, world)
        failed_to_make = ""
    except Exception:          # a generator bug is a recorded error, not a lost unit
        mission, failed_to_make = None, traceback.format_exc(limit=4)
    for policy, ref in zip(policies, table_refs, strict=True):
        base = base_row(unit, policy, campaign)
        t0 = time.perf_counter()
        if mission is None:
            missions.append(error_row(base, failed_to_make, time.perf_counter() - t0))
            continue
        m = mission.model_copy(update={"allocation": policy.allocation,
                                       "rates": policy.rates, "cpts": ref})
        try:
            result = run_policy(m, tables[ref], stall_limit, max_processes)
        except Runaway as stop:
            budget: _Budget = stop.args[1]
            row = error_row(base, "", time.perf_counter() - t0)
            row.update({"verdict": str(stop.args[0]), "error": None, "tasks": len(m.tasks),
                        "completed": len(budget.completed), "end_time": budget.t,
                        "mrta_processes": budget.processes,
                        "robot_failures": budget.robot_failures})
            missions.append(row)
            continue
        except Exception:
            missions.append(error_row(base, traceback.format_exc(limit=6),
                                       time.perf_counter() - t0))
            continue
        missions.append({**base, **mission_metrics(result), "error": None})
        attempts += [{**_attempt_base(base), **a} for a in attempt_rows(result)]
    return UnitResult(missions, attempts)


def run_policy(mission: Mission, tables: TableSet, stall_limit: float = 120.0,
               max_processes: int = 500) -> MissionResult:
    """One mission with the policy it names, as a campaign worker runs it (raises `Runaway`
    past the budget)."""
    with collected_after():
        return run_mission(mission, mission.seed, tables=tables, stall_limit=stall_limit,
                           on_event=_Budget(max_processes), kb_dir=MEMORY)


#: the collector's threshold of new objects during a run (CPython's default is 700)
RUN_GC_THRESHOLD = 50_000


@contextmanager
def collected_after(threshold: int = RUN_GC_THRESHOLD) -> Iterator[None]:
    """Run a mission with the cyclic garbage collector's young generation `threshold` objects
    deep, then collect the young generations once.

    Why: a simulated mission's agents, knowledge bases and messages hold each other (cycles)
    and live until the mission ends, so the collector's passes during a run free little and
    move the whole mission into the oldest generation, where only a full pass frees it: about
    48 ms every tenth Chapter 9 run in a worker, 9% of its CPU. With the deeper threshold a
    small mission's objects are still young at its end, and one pass frees them; a long or
    runaway mission still has passes every `threshold` objects, so its memory stays bounded.

    >>> import gc
    >>> before = gc.get_threshold()
    >>> with collected_after(10_000):
    ...     gc.get_threshold()[0]
    10000
    >>> gc.get_threshold() == before
    True
    """
    # a worker with several threads: the first run in raises the threshold, the last one out
    # restores what was there before the first
    with _RUNS_LOCK:
        if _RUNS.under_way == 0:
            _RUNS.before = gc.get_threshold()
            gc.set_threshold(max(threshold, _RUNS.before[0]), *_RUNS.before[1:])
        elif gc.get_threshold()[0] < threshold:
            gc.set_threshold(threshold, *_RUNS.before[1:])
        _RUNS.under_way += 1
    try:
        yield
    finally:
        with _RUNS_LOCK:
            _RUNS.under_way -= 1
            if _RUNS.under_way == 0:
                gc.set_threshold(*_RUNS.before)
        gc.collect(1)


@dataclass
class _RunsUnderWay:
    """How many runs are under way in this process, and the thresholds before the first."""

    under_way: int = 0
    before: tuple[int, ...] = ()


_RUNS = _RunsUnderWay()
_RUNS_LOCK = threading.Lock()


def base_row(unit: Unit, policy: PolicySpec, campaign: str) -> dict[str, Any]:
    return {"campaign": campaign, "cell": unit.cell.key, "family": unit.cell.family,
            "params": json.dumps(dict(unit.cell.params), sort_keys=True), "seed": unit.seed,
            "policy": policy.id, "allocation": policy.allocation, "rates": policy.rates,
            "tables": policy.tables}


def _attempt_base(base: Mapping[str, Any]) -> dict[str, Any]:
    keep = ("campaign", "cell", "family", "seed", "policy", "rates", "tables")
    return {k: base[k] for k in keep}


def error_row(base: dict[str, Any], error: str, wall: float) -> dict[str, Any]:
    row: dict[str, Any] = {c: None for c in MISSION_COLUMNS}
    row.update(base)
    row.update({"success": False, "verdict": "error", "wall_seconds": wall, "error": error})
    return row


def mission_metrics(r: MissionResult) -> dict[str, Any]:
    """What missions.parquet keeps of a run (besides who ran it)."""
    return {
        "success": bool(r.success), "verdict": r.verdict, "tasks": len(r.mission.tasks),
        "released": len(r.released), "completed": len(r.completed),
        "end_time": float(r.end_time), "makespan": float(r.end_time) if r.success else None,
        "distance": distance_driven(r), "mrta_processes": len(r.processes),
        "reallocations": reallocations(r.processes),
        "task_failures": sum(1 for a in r.attempts if not a["success"]),
        "robot_failures": sum(1 for e in r.events if e["kind"] == "robot_failure"),
        "attempts": len(r.attempts), "events": int(r.events_run),
        "wall_seconds": float(r.wall_seconds)}


def distance_driven(r: MissionResult) -> float:
    """Inches driven by the whole team (the world's true trajectories)."""
    last: dict[str, tuple[float, float]] = {}
    total = 0.0
    for _, rid, x, y in r.trajectory:
        if rid in last:
            total += math.dist(last[rid], (x, y))
        last[rid] = (x, y)
    return total


def reallocations(processes: Sequence[MrtaProcess]) -> int:
    """Tasks taken from the team that held them and given to another team."""
    held: dict[str, tuple[str, ...]] = {}
    n = 0
    for p in processes:
        for t, rs in p.new_assignments().items():
            if held.get(t) and held[t] != rs:
                n += 1
        held = dict(p.assignments)
    return n


def award_rate(processes: Sequence[MrtaProcess], robot: str, task: str,
               started: float) -> float | None:
    """The rate `robot` was awarded `task` with: its bid in the last process before `started`
    that gave it the task (None when no process priced the pair)."""
    for p in reversed(processes):
        if p.t <= started + 1e-9 and robot in p.assignments.get(task, ()) \
                and robot in p.robots and task in p.tasks:
            return p.rate(robot, task)
    return None


def attempt_rows(r: MissionResult) -> list[dict[str, Any]]:
    """One row per attempt: what the robot knew at the award (its evidence, condition
    estimates, the bid it won with, P(H=Yes | C=Yes, evidence)), what it recorded (`outcome`,
    what training reads) and what the world says happened (`true_outcome`: a look that missed
    a target that was there is a failure the robot cannot see; `cause`; the true conditions)."""
    out = []
    for a in r.attempts:
        ev = a["evidence"]
        rate = ev.get("rate")
        if rate is None:
            rate = award_rate(r.processes, str(a["robot"]), str(a["task"]),
                              float(a["started"]))
        task = r.mission.task(str(a["task"]))
        world = a.get("world") or {}          # the world's account: what really happened
        d = ev.get("d")
        out.append({
            "robot": str(a["robot"]), "task": task.id,
            "skills_needed": json.dumps(list(task.skills)),
            "started": float(a["started"]), "ended": float(a["ended"]),
            "predicted": None if rate is None else float(rate),
            "p_success": None if ev.get("p_success") is None else float(ev["p_success"]),
            "a": int(ev.get("a", 0)), "b": str(ev.get("b", "ST")),
            "d": None if d is None else float(d), "e": float(ev["e"]),
            "skills": json.dumps(ev.get("skills", {}), sort_keys=True),
            "conditions": json.dumps(ev.get("conditions", {}), sort_keys=True),
            "outcome": bool(a["success"]),
            "true_outcome": bool(world.get("success", a["success"])),
            "cause": world.get("cause"),
            "true_conditions": json.dumps(world.get("conditions", {}), sort_keys=True)})
    return out
