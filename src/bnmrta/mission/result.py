"""What a mission run produced: its MRTA processes, its timeline and its verdict.

Simulated and live runs end in the same `MissionResult`, built by `mission_result` from what
the mission's monitor saw and what the world logged, so a report, a test or a campaign reads
both the same way.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bnmrta.core.domain import Mission, Task
from bnmrta.mission.monitor import check_invariants
from bnmrta.world.outcomes import attempt_accounts

if TYPE_CHECKING:
    from bnmrta.mission.monitor import Monitor
    from bnmrta.world.sim import World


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

    @classmethod
    def from_event(cls, e: Mapping[str, Any]) -> MrtaProcess:
        """The process an auctioneer's `allocation` event describes."""
        return cls(
            process=str(e["process"]), t=float(e["t"]), announced_at=float(e["announced_at"]),
            auctioneer=str(e["robot"]), reasons=tuple(e["reasons"]), tasks=tuple(e["tasks"]),
            robots=tuple(e["robots"]),
            rates=tuple(tuple(float(x) for x in r) for r in e["rates"]),
            assignments={t: tuple(rs) for t, rs in e["assignments"].items()},
            missing=tuple(e["missing"]), kept={t: tuple(rs) for t, rs in e["kept"].items()},
            solver=str(e.get("solver", "")), optimal=bool(e.get("optimal", True)))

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
    #: tasks added at run time (their specs, as the agents reported them) and the times at
    #: which tasks were cancelled
    added: dict[str, Task] = field(default_factory=dict)
    cancelled: dict[str, float] = field(default_factory=dict)

    @property
    def tasks(self) -> tuple[Task, ...]:
        """The mission's tasks, then those added at run time."""
        return (*self.mission.tasks, *self.added.values())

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


def mission_result(mission: Mission, seed: int, monitor: Monitor | None, world: World | None,
                   *, unfinished: str, end_time: float, attempts: Sequence[dict[str, Any]],
                   network: dict[str, int], wall_seconds: float, events_run: int | None = None,
                   kb_dir: Path | None = None) -> MissionResult:
    """The result of a run from its monitor and world (either None when it never started).

    `unfinished` is the verdict when the mission did not complete and no invariant broke
    (stalled, time limit, terminated)."""
    agent_events = monitor.events if monitor is not None else []
    processes = [MrtaProcess.from_event(e) for e in agent_events if e["kind"] == "allocation"]
    world_events = [{"kind": e.kind, **e.as_dict()} for e in world.events] \
        if world is not None else []
    events = sorted(agent_events + world_events, key=lambda e: float(e.get("t", 0.0)))
    completed = dict(monitor.completed) if monitor is not None else {}
    violations = check_invariants(mission, processes, completed, agent_events)
    success = monitor is not None and monitor.done and not violations
    verdict = ("all tasks completed" if success else
               f"invariant violated: {violations[0]}" if violations else unfinished)
    trajectory = [(p.t, p.robot, p.x, p.y) for p in world.trajectory] \
        if world is not None else []
    ordered = sorted(attempts, key=lambda a: (a["started"], a["robot"]))
    if world is not None:       # what really happened, from the world's log
        skills = {t.id: t.skills for t in mission.tasks + mission.scheduled_tasks}
        ordered = [{**a, "world": acc} for a, acc in
                   zip(ordered, attempt_accounts(world.events, ordered, skills), strict=True)]
    return MissionResult(
        mission=mission, seed=seed, success=success, verdict=verdict, end_time=end_time,
        processes=processes, events=events,
        released=dict(monitor.released) if monitor is not None else {}, completed=completed,
        found=dict(monitor.found) if monitor is not None else {}, trajectory=trajectory,
        attempts=ordered, network=network, wall_seconds=wall_seconds,
        events_run=len(events) if events_run is None else events_run, kb_dir=kb_dir,
        violations=violations,
        added={t: monitor.tasks[t] for t in monitor.added} if monitor is not None else {},
        cancelled=dict(monitor.cancelled) if monitor is not None else {})
