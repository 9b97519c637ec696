"""Mission-wide settings every agent reads: the rules, the set-up, and the protocol's timings."""

from __future__ import annotations

from dataclasses import dataclass, field

from bnmrta.core.domain import Mission, SystemSpec, Task
from bnmrta.core.tables import TableSet


@dataclass(frozen=True)
class Settings:
    """Static for a mission: shared by all robots (each still decides from its own KB).

    Timings are in mission seconds. `bid_timeout` is how long an auctioneer waits for bids
    (missing ones are treated as absent); `ack_timeout` and `award_retries` bound how hard it
    tries to deliver an award; heartbeats let backup agents and elections notice silence.
    """

    mission: Mission
    tables: TableSet
    bid_timeout: float = 1.0
    heartbeat_period: float = 1.0
    heartbeat_timeout: float = 3.5
    coordinator_period: float = 1.0
    coordinator_timeout: float = 3.5
    election_timeout: float = 0.5
    pose_period: float = 2.0
    liveness_timeout: float = 7.0
    condition_period: float = 0.5
    sensor_period: float = 0.5
    recheck_period: float = 5.0
    ack_timeout: float = 0.2
    award_retries: int = 10
    need_timeout: float = 3.0
    need_retries: int = 5
    #: triggers arriving within this long of the first share one MRTA process
    settle: float = 0.05
    #: the settle of a process an operator's request triggers (one deliberate event: nothing
    #: to wait for, so 0 by default; `world.request_settle` in the mission)
    request_settle: float = 0.0
    #: at least this long between the starts of two MRTA processes (triggers meanwhile are
    #: merged); 0 runs one process per trigger, as the thesis does
    min_interval: float = 0.0
    #: at most `process_burst` MRTA processes start within any `process_window` seconds; more
    #: triggers wait and are merged (a livelock of processes re-awarding what fails at once
    #: is slowed to this; the shipped missions start at most 8 in 10 s, under 20% loss)
    process_burst: int = 20
    process_window: float = 10.0
    #: claims a robot sends (`ack_timeout` apart) before it starts a task of an award not
    #: every robot acknowledged (`bnmrta.agents.claims`)
    claim_tries: int = 10
    #: the auctioneer's bid window grows while bids arrive late, up to this many bid_timeouts
    max_bid_window: float = 5.0
    coop_period: float = 1.0
    max_replans: int = 5
    order: tuple[str, ...] = field(default=())
    #: the mission's system (how the team coordinates)
    system: SystemSpec = field(init=False, repr=False, compare=False)
    _release_index: dict[str, tuple[tuple[str, str, float], ...]] = field(
        init=False, repr=False, compare=False)
    _dependents: dict[str, tuple[str, ...]] = field(init=False, repr=False, compare=False)
    _rank: dict[str, int] = field(init=False, repr=False, compare=False)
    _candidates: tuple[str, ...] = field(init=False, repr=False, compare=False)

    @classmethod
    def from_mission(cls, mission: Mission, tables: TableSet, **overrides: float) -> Settings:
        w = mission.world
        base: dict[str, float] = {"bid_timeout": w.bid_timeout,
                                  "request_settle": w.request_settle,
                                  "condition_period": max(w.tick, 0.25),
                                  "sensor_period": max(w.tick, 0.25)}
        base.update(overrides)
        return cls(mission=mission, tables=tables,
                   order=tuple(r.id for r in mission.robots), **base)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        # what agents look up again and again, made once (the mission never changes): set
        # here, not by defaults, which a mypyc-compiled dataclass leaves unset
        tasks = self.mission.tasks
        deps: dict[str, list[str]] = {}
        for t in tasks:
            for dep in t.release_dependencies():
                deps.setdefault(dep, []).append(t.id)
        init = object.__setattr__
        init(self, "_release_index", {t.id: release_conditions_of(t) for t in tasks})
        init(self, "_dependents", {k: tuple(dict.fromkeys(v)) for k, v in deps.items()})
        init(self, "system", self.mission.system)
        init(self, "_rank", {r: i for i, r in reversed(list(enumerate(self.order)))})
        init(self, "_candidates", self._find_candidates())

    def release_conditions(self, tid: str) -> tuple[tuple[str, str, float], ...]:
        """A task's release conditions parsed once: (kind, task, seconds) with kind "t",
        "found", "completed" or "released" ("start" needs nothing and is left out)."""
        return self._release_index[tid]

    def dependents(self, tid: str) -> tuple[str, ...]:
        """Tasks whose release waits on `tid` (found:, completed: or released:)."""
        return self._dependents.get(tid, ())

    @property
    def threshold(self) -> float:
        return self.mission.threshold

    def rank(self, robot_id: str) -> int:
        """Election priority: the robot's place in the mission's robot list (0 is first;
        a robot not in it after all)."""
        return self._rank.get(robot_id, len(self.order))

    def team_of(self, robot_id: str) -> str | None:
        for team, members in self.system.teams.items():
            if robot_id in members:
                return team
        return None

    def leader_of(self, robot_id: str) -> str | None:
        team = self.team_of(robot_id)
        return self.system.leaders.get(team) if team is not None else None

    def candidates(self) -> tuple[str, ...]:
        """Robots that may run the auction, best first (Figs. 7.2-7.8)."""
        return self._candidates

    def _find_candidates(self) -> tuple[str, ...]:
        sysk = self.system
        if sysk.kind == "centralized":
            return (sysk.controller,) if sysk.controller else ()
        if sysk.kind == "decentralized":
            return tuple(sorted(sysk.leaders.values(), key=self.rank))
        return self.order

    def detection_tasks(self) -> frozenset[str]:
        """Tasks whose work is looking for a target: those another task's release waits on
        with ``found:``. Other camera tasks (Chapter 8's, Task 7's gathering) only drive."""
        out = set()
        for t in self.mission.tasks:
            for c in t.release:
                if c.startswith("found:"):
                    out.add(c.partition(":")[2])
        return frozenset(out)


def release_conditions_of(task: Task) -> tuple[tuple[str, str, float], ...]:
    """A task's release conditions as (kind, task, seconds): kind "t" (at that mission time),
    "found", "completed" or "released" (of that task); "start" needs nothing and is left out."""
    conds = []
    for c in task.release:
        if c.startswith("t="):
            conds.append(("t", "", float(c[2:])))
        elif c != "start":
            kind, _, dep = c.partition(":")
            conds.append((kind, dep, 0.0))
    return tuple(conds)
