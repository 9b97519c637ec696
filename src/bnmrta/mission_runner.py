"""Whole missions in simulation: runtime + world + one agent node per robot, run to the end.

`run_mission` builds the simulated runtime (seeded network), the simulated world (which
schedules the mission's faults), and each robot's node with its own knowledge base, then runs
the discrete-event loop until every task that can be released has been completed, the mission
stalls, or its time limit passes. The runner only watches: it collects what agents and the world
report into one timeline and derives the MRTA history and the invariants from it.

`run_command` is `bnmrta run`: live progress with rich, a report folder, the mission's attempts
appended as training records, exit code 0 (success), 1 (failure) or 2 (bad input).
"""

from __future__ import annotations

import re
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bnmrta.agents.framework import RobotContext, RobotNode
from bnmrta.agents.knowledge import GridCache
from bnmrta.agents.settings import Settings
from bnmrta.agents.setups import build_node, seed_kb
from bnmrta.core.domain import Mission
from bnmrta.core.tables import TableSet
from bnmrta.kb import KnowledgeBase
from bnmrta.rates import mission_tables
from bnmrta.runtime.sim import SimRuntime
from bnmrta.world.sim import World

_T = re.compile(r"t=(\d+(?:\.\d+)?)")


@dataclass(frozen=True)
class MrtaProcess:
    """One MRTA process as the auctioneer ran it: trigger, offered tasks, rates, allocation."""

    process: str
    t: float
    announced_at: float
    auctioneer: str
    reasons: tuple[str, ...]
    tasks: tuple[str, ...]
    robots: tuple[str, ...]
    rates: tuple[tuple[float, ...], ...]
    assignments: dict[str, tuple[str, ...]]
    missing: tuple[str, ...]
    kept: dict[str, tuple[str, ...]]
    solver: str
    optimal: bool

    def rate(self, robot: str, task: str) -> float:
        return self.rates[self.robots.index(robot)][self.tasks.index(task)]

    def new_assignments(self) -> dict[str, tuple[str, ...]]:
        """Assignments of the tasks that were offered (not those kept for a silent robot)."""
        return {t: rs for t, rs in self.assignments.items() if t not in self.kept}

    def to_json_dict(self) -> dict[str, Any]:
        return {"process": self.process, "t": self.t, "announced_at": self.announced_at,
                "auctioneer": self.auctioneer, "reasons": list(self.reasons),
                "tasks": list(self.tasks), "robots": list(self.robots),
                "rates": [list(r) for r in self.rates],
                "assignments": {t: list(r) for t, r in self.assignments.items()},
                "missing": list(self.missing), "solver": self.solver, "optimal": self.optimal}


@dataclass
class MissionResult:
    """What happened: the MRTA history, the timeline, the verdict."""

    mission: Mission
    seed: int
    success: bool
    verdict: str
    end_time: float
    processes: list[MrtaProcess]
    events: list[dict[str, Any]]
    released: dict[str, float]
    completed: dict[str, list[float]]
    found: dict[str, bool | None]
    trajectory: list[tuple[float, str, float, float]]
    attempts: list[dict[str, Any]]
    network: dict[str, int]
    wall_seconds: float
    events_run: int
    kb_dir: Path | None = None
    violations: list[str] = field(default_factory=list)

    def allocation_sequence(self) -> list[dict[str, tuple[str, ...]]]:
        """The new assignments of each process that changed who does what, in order."""
        out: list[dict[str, tuple[str, ...]]] = []
        held: dict[str, tuple[str, ...]] = {}
        for p in self.processes:
            changes = {t: rs for t, rs in p.new_assignments().items() if held.get(t) != rs}
            held = dict(p.assignments)
            if changes:
                out.append(changes)
        return out


class Monitor:
    """Collects agents' and world events; knows when the mission is over."""

    def __init__(self, mission: Mission, runtime: SimRuntime,
                 on_event: Callable[[dict[str, Any]], None] | None) -> None:
        self.mission = mission
        self.runtime = runtime
        self.events: list[dict[str, Any]] = []
        self.completed: dict[str, list[float]] = {}
        self.found: dict[str, bool | None] = {}
        self.released: dict[str, float] = {}
        self.on_event = on_event
        self.last_progress = 0.0
        self.done = False
        self._pending = {t.id for t in mission.tasks}
        self._check_releases()

    def emit(self, kind: str, data: dict[str, Any]) -> None:
        ev = {"kind": kind, **data}
        self.events.append(ev)
        if kind in ("allocation", "task_started", "robot_done", "task_completed", "takeover",
                    "auctioneer_elected", "task_failed"):
            self.last_progress = self.runtime.now()
        if kind == "task_completed":
            tid = str(data["task"])
            self.completed.setdefault(tid, []).append(float(data["t"]))
            if tid not in self.found or self.found[tid] is None:
                self.found[tid] = data.get("found")
            self._check_releases()
        if self.on_event is not None:
            self.on_event(ev)

    def _check_releases(self) -> None:
        now = self.runtime.now()
        for t in self.mission.tasks:
            if t.id in self.released:
                continue
            if self._ready(t.release, now):
                self.released[t.id] = now
                ev = {"kind": "task_released", "t": now, "task": t.id}
                self.events.append(ev)
                if self.on_event is not None:
                    self.on_event(ev)
        self.done = all(self._resolved(t.id) for t in self.mission.tasks)

    def _ready(self, conds: tuple[str, ...], now: float) -> bool:
        for c in conds:
            if c == "start":
                continue
            m = _T.fullmatch(c)
            if m:
                if now + 1e-9 < float(m.group(1)):
                    return False
                continue
            kind, _, tid = c.partition(":")
            if kind == "found" and not (tid in self.completed and self.found.get(tid)):
                return False
            if kind == "completed" and tid not in self.completed:
                return False
            if kind == "released" and tid not in self.released:
                return False
        return True

    def releasable(self, tid: str, seen: frozenset[str] = frozenset()) -> bool:
        """Could the task still be released (False once a condition can never hold)?"""
        if tid in self.released or tid in seen:
            return tid in self.released
        for c in self.mission.task(tid).release:
            kind, _, dep = c.partition(":")
            if kind == "found" and dep in self.completed and self.found.get(dep) is False:
                return False
            if dep and kind in ("found", "completed", "released") and not self.releasable(
                    dep, seen | {tid}):
                return False
        return True

    def _resolved(self, tid: str) -> bool:
        return tid in self.completed or not self.releasable(tid)

    def tick_releases(self) -> None:
        self._check_releases()


def time_points(mission: Mission) -> list[float]:
    out = []
    for t in mission.tasks:
        for c in t.release:
            m = _T.fullmatch(c)
            if m:
                out.append(float(m.group(1)))
    return sorted(set(out))


def run_mission(mission: Mission, seed: int | None = None, *,
                tables: TableSet | None = None, kb_dir: str | Path | None = None,
                on_event: Callable[[dict[str, Any]], None] | None = None,
                settings: dict[str, float] | None = None,
                crashes: Sequence[tuple[float, str]] = (),
                kills: Sequence[tuple[float, str, str]] = (),
                until: float | None = None, stall_limit: float = 300.0) -> MissionResult:
    """Simulate a mission to its end. `crashes` (time, robot) kill a robot's computer;
    `kills` (time, robot, agent) crash one agent (its backup should take over)."""
    wall0 = time.perf_counter()
    seed = mission.seed if seed is None else seed
    runtime = SimRuntime(mission.network, seed=seed)
    world = World(mission, runtime, np.random.default_rng(seed))
    ts = tables or mission_tables(mission)
    cfg = Settings.from_mission(mission, ts, **(settings or {}))
    monitor = Monitor(mission, runtime, on_event)
    tmp: tempfile.TemporaryDirectory[str] | None = None
    if kb_dir is None:
        shm = Path("/dev/shm")   # a simulated fleet's KBs may as well live in memory
        tmp = tempfile.TemporaryDirectory(prefix="bnmrta-mission-",
                                          dir=str(shm) if shm.is_dir() else None)
        base = Path(tmp.name)
    else:
        base = Path(kb_dir)
        base.mkdir(parents=True, exist_ok=True)
    shared: dict[str, Any] = {"grids": GridCache(mission)}
    nodes: dict[str, RobotNode] = {}
    kbs: dict[str, KnowledgeBase] = {}
    try:
        for r in mission.robots:
            path = base / f"{r.id}.sqlite"
            if path.exists():
                path.unlink()
            kb = KnowledgeBase(path, r.id, durable=False)
            seed_kb(kb, mission, r.id)
            kbs[r.id] = kb
            ctx = RobotContext(r.id, runtime, kb, cfg, world.hardware(r.id), monitor.emit, shared)
            nodes[r.id] = build_node(ctx)
        for n in nodes.values():
            n.start()
        for tp in time_points(mission):
            runtime.call_later(tp, monitor.tick_releases)
        for t, rid in crashes:
            def crash(rid: str = rid) -> None:
                nodes[rid].crash()
                runtime.set_node_down(rid)
                monitor.emit("node_crashed", {"t": runtime.now(), "robot": rid})
            runtime.call_later(t, crash)
        for t, rid, agent in kills:
            def kill(rid: str = rid, agent: str = agent) -> None:
                nodes[rid].agent(agent).kill()
                monitor.emit("agent_killed", {"t": runtime.now(), "robot": rid, "agent": agent})
            runtime.call_later(t, kill)
        limit = min(mission.world.time_limit, until) if until is not None else \
            mission.world.time_limit
        stalled = [False]

        def stop() -> bool:
            if monitor.done:
                return True
            if runtime.now() - monitor.last_progress > stall_limit:
                stalled[0] = True
                return True
            return False
        runtime.run(until=limit, stop=stop)
        # let the last award/ack exchange settle (a short, bounded drain)
        end = runtime.now()
        for n in nodes.values():
            n.stop()
        attempts = []
        for kb in kbs.values():
            attempts += kb.attempts()
        attempts.sort(key=lambda a: (a["started"], a["robot"]))
    finally:
        for kb in kbs.values():
            kb.db.close()
        if tmp is not None:
            tmp.cleanup()
    processes = [process_from_event(e) for e in monitor.events if e["kind"] == "allocation"]
    events = sorted(monitor.events + [{"kind": e.kind, **e.as_dict()} for e in world.events],
                    key=lambda e: float(e.get("t", 0.0)))
    violations = check_invariants(mission, processes, monitor.completed, monitor.events)
    success = monitor.done and not violations
    verdict = ("all tasks completed" if success else
               f"invariant violated: {violations[0]}" if violations else
               "stalled" if stalled[0] else "time limit reached")
    traj = [(p.t, p.robot, p.x, p.y) for p in world.trajectory]
    st = runtime.stats
    return MissionResult(
        mission=mission, seed=seed, success=success, verdict=verdict, end_time=end,
        processes=processes, events=events, released=dict(monitor.released),
        completed=dict(monitor.completed), found=dict(monitor.found), trajectory=traj,
        attempts=attempts,
        network={"sent": st.sent, "delivered": st.delivered, "dropped": st.dropped,
                 "duplicated": st.duplicated, "local": st.local},
        wall_seconds=time.perf_counter() - wall0, events_run=runtime.events_run,
        kb_dir=None if tmp is not None else base, violations=violations)


def process_from_event(e: dict[str, Any]) -> MrtaProcess:
    return MrtaProcess(
        process=str(e["process"]), t=float(e["t"]), announced_at=float(e["announced_at"]),
        auctioneer=str(e["robot"]), reasons=tuple(e["reasons"]), tasks=tuple(e["tasks"]),
        robots=tuple(e["robots"]), rates=tuple(tuple(float(x) for x in r) for r in e["rates"]),
        assignments={t: tuple(rs) for t, rs in e["assignments"].items()},
        missing=tuple(e["missing"]), kept={t: tuple(rs) for t, rs in e["kept"].items()},
        solver=str(e.get("solver", "")), optimal=bool(e.get("optimal", True)))


def check_invariants(mission: Mission, processes: Sequence[MrtaProcess],
                     completed: dict[str, list[float]],
                     events: Sequence[dict[str, Any]] = ()) -> list[str]:
    """No robot on two tasks, no task over its team size (in every allocation and in what the
    robots actually executed, at every instant), no task completed twice."""
    out = []
    for p in processes:
        seen: dict[str, str] = {}
        for t, rs in p.assignments.items():
            size = mission.task(t).robots.count
            if size is not None and len(rs) > size:
                out.append(f"process {p.process}: task {t} has {len(rs)} robots, needs {size}")
            for r in rs:
                if r in seen:
                    out.append(f"process {p.process}: robot {r} on {seen[r]} and {t}")
                seen[r] = t
    doing: dict[str, str] = {}
    for e in events:
        rid, kind = e.get("robot"), e["kind"]
        if not isinstance(rid, str):
            continue
        if kind == "task_started":
            tid = str(e["task"])
            if rid in doing:
                out.append(f"t={e['t']:.2f}: {rid} starts {tid} while on {doing[rid]}")
            doing[rid] = tid
            on = sum(1 for x in doing.values() if x == tid)
            size = mission.task(tid).robots.count
            if size is not None and on > size:
                out.append(f"t={e['t']:.2f}: {on} robots execute {tid}, its team is {size}")
        elif kind in ("robot_done", "task_abandoned", "task_failed", "node_crashed"):
            doing.pop(rid, None)
    for t, times in completed.items():
        if len(times) > 1:
            out.append(f"task {t} completed {len(times)} times")
    return out


def run_command(scenario_path: str | Path, report_dir: str | Path | None = None,
                seed: int | None = None) -> int:
    """`bnmrta run`: see `bnmrta.report.cli.run_command`."""
    from bnmrta.report.cli import run_command as _run

    return _run(scenario_path, report_dir, seed)

