"""The state a viewer sees, folded from a mission's event stream and its robots' true poses.

One fold for every source (a simulated run, a live team, a replayed report): `MissionView`
takes the monitor's and the world's events (`MissionResult.events` kinds) one by one, and true
pose samples, and keeps the map (known, unknown, appeared and sensed obstacles), every robot
(pose, trail, battery, status, held task), every task (status, holders, priority), the MRTA
processes with their rate tables and allocations, and the event log. `snapshot()` is the whole
state as JSON; `delta(since)` what changed after revision `since` (each change stamps the item
with the next revision), which is how a websocket sends only what a page has not seen.

Pure: no clock, no thread, no I/O; its callers serialise access (`bnmrta.serve.hub`).

>>> from bnmrta.io.mission_file import mission_from_document
>>> m = mission_from_document({"robots": [{"id": "R1", "skills": ["driving"], "battery": 3.0,
...     "position": [0, 0]}], "tasks": [{"id": "T1", "skills": ["driving"],
...     "target": [4, 0]}]}, "example")
>>> v = MissionView(m)
>>> v.apply({"kind": "task_released", "t": 0.0, "task": "T1"})
>>> v.apply({"kind": "allocation", "t": 0.1, "robot": "R1", "process": "1:R1",
...          "tasks": ["T1"], "robots": ["R1"], "rates": [[0.9]],
...          "assignments": {"T1": ["R1"]}, "reasons": ["task release"]})
>>> v.move(1.0, "R1", 2.0, 0.0)
>>> s = v.snapshot()
>>> s["tasks"][0]["status"], s["tasks"][0]["holders"], s["robots"][0]["task"]
('allocated', ['R1'], 'T1')
>>> round(s["robots"][0]["battery"], 4)      # 3.0 V less 0.0005 V per inch driven
2.999
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from bnmrta.core.domain import Mission

#: events kept for `delta` (older ones are only in the report's timeline)
EVENT_LOG = 5000
#: events a snapshot carries
SNAPSHOT_EVENTS = 300
#: points kept per robot trail
TRAIL = 2000
#: a pose sample closer than this (inches) to the trail's last point does not extend it
TRAIL_STEP = 0.25

#: robot statuses, as the page shows them
IDLE, WORKING, FAILED, CRASHED, OUT_OF_SERVICE = (
    "idle", "working", "failed", "crashed", "out of service")
#: task statuses
PENDING, RELEASED, ALLOCATED, IN_PROGRESS, COMPLETED, CANCELLED = (
    "pending", "released", "allocated", "in progress", "completed", "cancelled")

#: agent events that end a robot's work on its task
_TASK_ENDS = frozenset({"robot_done", "task_abandoned", "task_failed"})


@dataclass
class _Robot:
    id: str
    x: float
    y: float
    battery: float
    drain: float
    skills: list[str]
    alive: bool = True
    crashed: bool = False
    out_of_service: bool = False
    holds: str | None = None        # the task the last allocation gave it
    executing: str | None = None    # the task it started and has not ended
    trail: deque[tuple[float, float, float]] = field(
        default_factory=lambda: deque(maxlen=TRAIL))
    rev: int = 0

    @property
    def status(self) -> str:
        if not self.alive:
            return FAILED
        if self.crashed:
            return CRASHED
        if self.out_of_service:
            return OUT_OF_SERVICE
        return WORKING if self.executing is not None else IDLE

    def as_json(self, trail: bool) -> dict[str, Any]:
        d: dict[str, Any] = {"id": self.id, "x": self.x, "y": self.y,
                             "battery": self.battery, "status": self.status,
                             "task": self.executing or self.holds, "executing": self.executing,
                             "skills": self.skills}
        if trail:
            d["trail"] = [[round(x, 3), round(y, 3)] for _, x, y in self.trail]
        return d


@dataclass
class _Task:
    id: str
    skills: list[str]
    target: list[float]
    deliver_to: list[float] | None
    robots: str
    priority: str
    released: bool = False
    released_at: float | None = None
    completed_at: float | None = None
    found: bool | None = None
    cancelled: bool = False
    holders: list[str] = field(default_factory=list)
    working: set[str] = field(default_factory=set)
    rev: int = 0

    @property
    def status(self) -> str:
        if self.completed_at is not None:
            return COMPLETED
        if self.cancelled:
            return CANCELLED
        if self.working:
            return IN_PROGRESS
        if not self.released and not self.holders:
            return PENDING
        return ALLOCATED if self.holders else RELEASED

    def as_json(self) -> dict[str, Any]:
        return {"id": self.id, "status": self.status, "holders": list(self.holders),
                "working": sorted(self.working), "priority": self.priority,
                "skills": self.skills, "robots": self.robots, "target": self.target,
                "deliver_to": self.deliver_to, "released_at": self.released_at,
                "completed_at": self.completed_at, "found": self.found}


@dataclass
class _Obstacle:
    id: str
    box: list[list[float]]
    known: bool           # on the map the robots start with
    source: str           # "map", "fault" (appeared), "sensed" (a robot's finding)
    active: bool
    by: list[str] = field(default_factory=list)
    rev: int = 0

    def as_json(self) -> dict[str, Any]:
        return {"id": self.id, "box": self.box, "known": self.known, "source": self.source,
                "active": self.active, "by": self.by}


def _box(b: Any) -> list[list[float]]:
    return [[float(b[0][0]), float(b[0][1])], [float(b[1][0]), float(b[1][1])]]


class MissionView:
    """The fold of one mission's events and poses (module docstring)."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.rev = 0
        self.t = 0.0
        self.over = False
        self.verdict: str | None = None
        self.robots: dict[str, _Robot] = {
            r.id: _Robot(r.id, float(r.position[0]), float(r.position[1]), float(r.battery),
                         float(r.battery_drain), list(r.skills), alive=not r.failed)
            for r in mission.robots}
        for r in self.robots.values():
            r.trail.append((0.0, r.x, r.y))
        self.tasks: dict[str, _Task] = {t.id: self._task_of(t.model_dump(mode="json"))
                                        for t in mission.tasks}
        self.obstacles: dict[str, _Obstacle] = {}
        boxes = mission.map.obstacles if mission.map is not None else ()
        for i, b in enumerate(boxes):   # the world's numbering (`world.sim.World`)
            self.obstacles[f"w{i}"] = _Obstacle(
                f"w{i}", _box((b.min, b.max)), known=b.known and b.appears_at == 0.0,
                source="map", active=b.appears_at == 0.0)
        self.processes: list[dict[str, Any]] = []
        self.current: dict[str, Any] | None = None
        self.events: deque[tuple[int, dict[str, Any]]] = deque(maxlen=EVENT_LOG)
        self.event_count = 0
        self._static_rev = 0
        # the initial state is revision 1: a delta from 0 (a snapshot) carries all of it
        self.rev = 1
        for r in self.robots.values():
            r.rev = 1
        for t in self.tasks.values():
            t.rev = 1
        for o in self.obstacles.values():
            o.rev = 1

    # ------------------------------------------------------------------ input
    def apply(self, ev: dict[str, Any]) -> None:
        """Fold one event (an agent's, the world's, the world process's or a request's)."""
        kind = str(ev.get("kind", ""))
        self.t = max(self.t, float(ev.get("t", 0.0) or 0.0))
        rev = self._bump()
        self.event_count += 1
        self.events.append((rev, _log_entry(ev)))
        handler = _HANDLERS.get(kind)
        if handler is not None:
            handler(self, ev, rev)

    def move(self, t: float, robot: str, x: float, y: float, battery: float | None = None,
             alive: bool | None = None) -> None:
        """A true pose sample; without `battery` it is the mission's drain over the distance
        (what the simulated world computes, `world.sim`)."""
        r = self.robots.get(robot)
        if r is None:
            return
        self.t = max(self.t, t)
        moved = math.dist((r.x, r.y), (x, y))
        if battery is None:
            battery = r.battery - r.drain * moved
        if (moved == 0.0 and battery == r.battery
                and (alive is None or alive == r.alive)):
            return
        r.x, r.y, r.battery = float(x), float(y), float(battery)
        if alive is not None:
            r.alive = alive
        last = r.trail[-1] if r.trail else None
        if last is None or math.dist((last[1], last[2]), (x, y)) >= TRAIL_STEP:
            r.trail.append((t, r.x, r.y))
        r.rev = self._bump()

    def finish(self, verdict: str, t: float | None = None) -> None:
        """The mission is over."""
        self.over, self.verdict = True, verdict
        if t is not None:
            self.t = max(self.t, t)
        self._static_rev = self._bump()

    # ------------------------------------------------------------------ output
    def snapshot(self) -> dict[str, Any]:
        """The whole state (what a page draws on connecting), as JSON values."""
        m = self.mission
        bounds = m.map.bounds if m.map is not None else _bounds_of(m)
        out = self.delta(0, trails=True)
        out["events"] = out["events"][-SNAPSHOT_EVENTS:]
        out["mission"] = {
            "name": m.name, "system": m.system.kind, "threshold": m.threshold,
            "bounds": [list(bounds[0]), list(bounds[1])],
            "resolution": m.map.resolution if m.map is not None else 1.0,
            "time_limit": m.world.time_limit}
        return out

    def delta(self, since: int, *, trails: bool = False) -> dict[str, Any]:
        """What changed after revision `since`: robots, tasks, obstacles, processes and events
        stamped later, the current process, the clock. `rev` is the revision to ask from next."""
        return {
            "rev": self.rev, "t": self.t, "over": self.over, "verdict": self.verdict,
            "robots": [r.as_json(trails) for r in self.robots.values() if r.rev > since],
            "tasks": [t.as_json() for t in self.tasks.values() if t.rev > since],
            "obstacles": [o.as_json() for o in self.obstacles.values() if o.rev > since],
            "processes": [p for p in self.processes if p["rev"] > since],
            "current": self.current,
            "events": [e for rev, e in self.events if rev > since],
            "event_count": self.event_count}

    def part(self, name: str) -> list[dict[str, Any]]:
        """One list of the state, without trails: `robots`, `tasks`, `obstacles`,
        `processes` or `events` (the whole log kept)."""
        if name == "robots":
            return [r.as_json(False) for r in self.robots.values()]
        if name == "tasks":
            return [t.as_json() for t in self.tasks.values()]
        if name == "obstacles":
            return [o.as_json() for o in self.obstacles.values()]
        if name == "processes":
            return list(self.processes)
        if name == "events":
            return [e for _, e in self.events]
        raise KeyError(name)

    # ------------------------------------------------------------------ helpers
    def _bump(self) -> int:
        self.rev += 1
        return self.rev

    def _task_of(self, spec: dict[str, Any]) -> _Task:
        robots = spec.get("robots")
        size = robots.get("count") if isinstance(robots, dict) else robots
        if isinstance(robots, dict) and robots.get("all_with"):
            size = f"all:{robots['all_with']}"
        deliver = spec.get("deliver_to")
        return _Task(str(spec["id"]), [str(s) for s in spec.get("skills", [])],
                     [float(c) for c in spec["target"]],
                     None if deliver is None else [float(c) for c in deliver],
                     str(size if size is not None else 1), str(spec.get("priority", "medium")))

    def _set_holders(self, tid: str, holders: list[str], rev: int) -> None:
        t = self.tasks.get(tid)
        if t is None or t.holders == holders:
            return
        for rid in t.holders:
            r = self.robots.get(rid)
            if r is not None and r.holds == tid and rid not in holders:
                r.holds = None
                r.rev = rev
        t.holders = holders
        t.rev = rev
        for rid in holders:
            r = self.robots.get(rid)
            if r is not None and r.holds != tid:
                old = self.tasks.get(r.holds) if r.holds is not None else None
                if old is not None and rid in old.holders:
                    old.holders = [x for x in old.holders if x != rid]
                    old.rev = rev
                r.holds = tid
                r.rev = rev

    def _robot(self, ev: dict[str, Any]) -> _Robot | None:
        rid = ev.get("robot")
        return self.robots.get(rid) if isinstance(rid, str) else None

    # one method per event kind (the table `_HANDLERS` below)
    def _released(self, ev: dict[str, Any], rev: int) -> None:
        t = self.tasks.get(str(ev.get("task")))
        if t is not None and not t.released:
            t.released, t.released_at, t.rev = True, float(ev.get("t", 0.0)), rev

    def _announced(self, ev: dict[str, Any], rev: int) -> None:
        self.current = {"process": ev.get("process"), "t": ev.get("t"),
                        "auctioneer": ev.get("robot"), "tasks": list(ev.get("tasks", [])),
                        "reasons": list(ev.get("reasons", []))}

    def _allocated(self, ev: dict[str, Any], rev: int) -> None:
        assignments = {str(t): [str(r) for r in rs]
                       for t, rs in dict(ev.get("assignments", {})).items()}
        kept = {str(t): list(rs) for t, rs in dict(ev.get("kept", {})).items()}
        self.processes.append({
            "rev": rev, "process": ev.get("process"), "t": ev.get("t"),
            "announced_at": ev.get("announced_at"), "auctioneer": ev.get("robot"),
            "reasons": list(ev.get("reasons", [])), "tasks": list(ev.get("tasks", [])),
            "robots": list(ev.get("robots", [])), "rates": ev.get("rates", []),
            "assignments": assignments, "missing": list(ev.get("missing", [])),
            "kept": kept, "solver": ev.get("solver", ""), "optimal": ev.get("optimal", True)})
        if self.current is not None and self.current.get("process") == ev.get("process"):
            self.current = None
        for tid in {*ev.get("tasks", []), *assignments, *kept}:
            task = self.tasks.get(str(tid))
            if task is not None and task.completed_at is None:
                self._set_holders(task.id, assignments.get(task.id, []), rev)

    def _started(self, ev: dict[str, Any], rev: int) -> None:
        r, t = self._robot(ev), self.tasks.get(str(ev.get("task")))
        if r is None or t is None:
            return
        r.executing, r.rev = t.id, rev
        t.working.add(r.id)
        t.rev = rev

    def _ended(self, ev: dict[str, Any], rev: int) -> None:
        r = self._robot(ev)
        if r is None:
            return
        tid = r.executing if ev.get("task") is None else str(ev.get("task"))
        t = self.tasks.get(tid) if tid is not None else None
        if t is not None and r.id in t.working:
            t.working.discard(r.id)
            t.rev = rev
        if r.executing == tid:
            r.executing = None
        if ev.get("kind") == "task_abandoned" and r.holds == tid and t is not None:
            self._set_holders(t.id, [x for x in t.holders if x != r.id], rev)
        r.rev = rev

    def _completed(self, ev: dict[str, Any], rev: int) -> None:
        t = self.tasks.get(str(ev.get("task")))
        if t is None or t.completed_at is not None:
            return
        t.completed_at, t.found = float(ev.get("t", 0.0)), ev.get("found")
        t.working.clear()
        for rid in t.holders:
            r = self.robots.get(rid)
            if r is not None and r.holds == t.id:
                r.holds, r.rev = None, rev
                if r.executing == t.id:
                    r.executing = None
        t.rev = rev

    def _failed(self, ev: dict[str, Any], rev: int) -> None:
        r = self._robot(ev)
        if r is not None:
            r.alive, r.rev = False, rev

    def _crashed(self, ev: dict[str, Any], rev: int) -> None:
        r = self._robot(ev)
        if r is not None:
            r.crashed, r.executing, r.rev = True, None, rev
            for t in self.tasks.values():
                if r.id in t.working:
                    t.working.discard(r.id)
                    t.rev = rev

    def _rejoined(self, ev: dict[str, Any], rev: int) -> None:
        r = self._robot(ev)
        if r is not None:
            r.crashed, r.rev = False, rev

    def _appeared(self, ev: dict[str, Any], rev: int) -> None:
        oid = f"w{ev.get('obstacle')}"
        o = self.obstacles.get(oid)
        if o is None:
            o = self.obstacles[oid] = _Obstacle(oid, _box(ev["box"]), known=False,
                                                source=str(ev.get("source", "fault")),
                                                active=True)
        o.active, o.rev = True, rev

    def _sensed(self, ev: dict[str, Any], rev: int) -> None:
        r = self._robot(ev)
        part = ev.get("part")
        if r is None or part is None:
            return
        oid = f"s{ev.get('obstacle')}:{r.id}"
        self.obstacles[oid] = _Obstacle(oid, _box(part), known=False, source="sensed",
                                        active=True, by=[r.id], rev=rev)
        true = self.obstacles.get(f"w{ev.get('obstacle')}")
        if true is not None and r.id not in true.by:
            true.by.append(r.id)
            true.rev = rev

    # run-time requests, as the robots took them in (`bnmrta.agents.information`): each robot
    # reports what it applied, so these are idempotent
    def _added(self, ev: dict[str, Any], rev: int) -> None:
        spec = ev.get("spec")
        if isinstance(spec, dict) and str(spec.get("id")) not in self.tasks:
            t = self._task_of(spec)
            t.rev = rev
            self.tasks[t.id] = t

    def _cancelled(self, ev: dict[str, Any], rev: int) -> None:
        t = self.tasks.get(str(ev.get("task")))
        if t is not None and t.completed_at is None and not t.cancelled:
            t.cancelled, t.rev = True, rev
            t.working.clear()
            self._set_holders(t.id, [], rev)

    def _reprioritised(self, ev: dict[str, Any], rev: int) -> None:
        t = self.tasks.get(str(ev.get("task")))
        if t is not None and ev.get("priority") is not None:
            t.priority, t.rev = str(ev["priority"]), rev

    def _service(self, ev: dict[str, Any], rev: int) -> None:
        r = self.robots.get(str(ev.get("of")))
        if r is not None:
            r.out_of_service, r.rev = ev.get("kind") == "robot_out_of_service", rev


_HANDLERS = {
    "task_released": MissionView._released,
    "announcement": MissionView._announced,
    "allocation": MissionView._allocated,
    "task_started": MissionView._started,
    "robot_done": MissionView._ended,
    "task_abandoned": MissionView._ended,
    "task_failed": MissionView._ended,
    "task_completed": MissionView._completed,
    "robot_failure": MissionView._failed,
    "node_crashed": MissionView._crashed,
    "node_rejoined": MissionView._rejoined,
    "obstacle_appeared": MissionView._appeared,
    "obstacle_sensed": MissionView._sensed,
    "task_added": MissionView._added,
    "task_cancelled": MissionView._cancelled,
    "priority_changed": MissionView._reprioritised,
    "robot_out_of_service": MissionView._service,
    "robot_returned": MissionView._service,
}

#: event fields too big for the log (a process's rate table is in `processes`)
_BULKY = frozenset({"rates", "robots", "assignments", "kept", "bidders", "boxes", "spec"})


def _log_entry(ev: dict[str, Any]) -> dict[str, Any]:
    """An event as the log shows it: its small fields, the big ones summarised."""
    out = {k: v for k, v in ev.items() if k not in _BULKY and k != "agent"}
    if "assignments" in ev:
        out["assignments"] = {t: list(rs) for t, rs in dict(ev["assignments"]).items()}
    return out


def _bounds_of(m: Mission) -> tuple[tuple[float, float], tuple[float, float]]:
    """A frame around the robots and tasks when the mission has no map."""
    pts = [r.position for r in m.robots] + [t.target for t in m.tasks]
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    pad = 5.0
    return ((min(xs) - pad, min(ys) - pad), (max(xs) + pad, max(ys) + pad))
