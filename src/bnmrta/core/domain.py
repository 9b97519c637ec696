"""Domain types: robots, tasks, maps and missions.

These are frozen pydantic models, so one definition both validates what users write (the mission
file is only a serialisation of `Mission`) and serves the core as plain immutable values. Nothing
here reads files; `bnmrta.io.mission_file` does that.
"""

from __future__ import annotations

import math
import re
from enum import StrEnum
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

Point = tuple[float, float]

#: Skills every mission knows without declaring them (the thesis's four); a mission may declare
#: its own catalogue with `skills:`.
BUILTIN_SKILLS: tuple[str, ...] = ("driving", "camera", "arm", "sensor")

_ID = r"^[A-Za-z_][A-Za-z0-9_.\-]*$"
_SKILL = r"^[a-z][a-z0-9_\-]*$"


class Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class RobotType(StrEnum):
    """Node B: a single-task or multi-task robot."""

    ST = "ST"
    MT = "MT"


class Priority(StrEnum):
    """Task priority for Rule VI; `rank` orders them, highest first."""

    HIGH = "high"
    MEDIUM = "medium"
    LOW = "low"

    @property
    def rank(self) -> int:
        """0 for the highest priority."""
        return _PRIORITY_RANK[self]


_PRIORITY_RANK = {Priority.HIGH: 0, Priority.MEDIUM: 1, Priority.LOW: 2}


class Robot(Frozen):
    """One robot as the task networks see it (evidence for nodes A, B, D, E and the skills).

    >>> r = Robot(id="R1", skills=("driving", "camera"), battery=3.3, position=(0, -10))
    >>> r.type, r.a_state, r.speed, r.working
    (<RobotType.ST: 'ST'>, 0, 2.0, True)
    >>> Robot(id="R2", skills=("driving",), battery=3.1, position=(0, 0),
    ...       failed=True).skill_failed("driving")
    True
    """

    id: Annotated[str, Field(pattern=_ID)]
    type: RobotType = RobotType.ST
    other_tasks: Annotated[int, Field(ge=0)] = 0
    skills: tuple[Annotated[str, Field(pattern=_SKILL)], ...]
    skill_condition: dict[str, Annotated[float, Field(ge=0.0, le=1.0)]] = Field(
        default_factory=dict
    )
    battery: Annotated[float, Field(gt=0.0, lt=100.0)]
    position: Point
    speed: Annotated[float, Field(gt=0.0)] = 2.0
    failed: bool = False
    failed_skills: tuple[str, ...] = ()
    sensor_range: Annotated[float, Field(ge=0.0)] = 6.0
    battery_drain: Annotated[float, Field(ge=0.0)] = 0.0005

    @field_validator("skills")
    @classmethod
    def _unique_skills(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if len(set(v)) != len(v):
            raise ValueError(f"skill listed twice: {sorted(v)}")
        return v

    @model_validator(mode="after")
    def _conditions_name_own_skills(self) -> Robot:
        for s in self.skill_condition:
            if s not in self.skills:
                raise ValueError(f"skill_condition names {s!r}, which the robot does not have")
        for s in self.failed_skills:
            if s not in self.skills:
                raise ValueError(f"failed_skills names {s!r}, which the robot does not have")
        if not all(math.isfinite(c) for c in self.position):
            raise ValueError("position must be finite")
        return self

    @property
    def a_state(self) -> int:
        """Node A's state index: 0, 1, 2 or 'more than 2' (3)."""
        return min(self.other_tasks, 3)

    @property
    def working(self) -> bool:
        return not self.failed

    def skill_failed(self, skill: str) -> bool:
        """A failed robot loses its driving (Table 6.9); `failed_skills` names others."""
        return skill in self.failed_skills or (self.failed and skill == "driving")


class TeamSize(Frozen):
    """How many robots a task takes: exactly `count`, or every working robot with `all_with`."""

    count: int | None = None
    all_with: str | None = None

    @model_validator(mode="after")
    def _one_of(self) -> TeamSize:
        if (self.count is None) == (self.all_with is None):
            raise ValueError("give either a robot count or all:SKILL")
        if self.count is not None and self.count < 1:
            raise ValueError("a task needs at least one robot")
        return self

    @property
    def is_multi(self) -> bool:
        return self.all_with is not None or (self.count or 0) > 1

    def __str__(self) -> str:
        return f"all:{self.all_with}" if self.all_with else str(self.count)


def parse_team_size(value: Any) -> TeamSize:
    """Accept `1`, `3` or `"all:camera"` as the mission file writes them."""
    if isinstance(value, TeamSize):
        return value
    if isinstance(value, dict):
        return TeamSize.model_validate(value)
    if isinstance(value, bool):
        raise ValueError("robots must be a positive integer or 'all:SKILL'")
    if isinstance(value, int):
        return TeamSize(count=value)
    if isinstance(value, str):
        m = re.fullmatch(r"all:([a-z][a-z0-9_\-]*)", value.strip())
        if m:
            return TeamSize(all_with=m.group(1))
        if value.strip().isdigit():
            return TeamSize(count=int(value))
    raise ValueError(f"robots must be a positive integer or 'all:SKILL', not {value!r}")


class Task(Frozen):
    """One task of a mission (Tables 8.1 and 9.1).

    `robots` is a count or ``"all:SKILL"`` (every working robot with the skill):

    >>> t = Task(id="T4", robots=2, skills=("driving", "arm"), target=(-20, 0))
    >>> t.is_multi, t.priority.rank, t.at_start
    (True, 1, True)
    >>> Task(id="T2", skills=("driving",), target=(0, 0), release="found:T1").release_dependencies()
    ('T1',)
    """

    id: Annotated[str, Field(pattern=_ID)]
    robots: TeamSize = TeamSize(count=1)
    skills: tuple[Annotated[str, Field(pattern=_SKILL)], ...]
    target: Point
    deliver_to: Point | None = None
    work_time: Annotated[float, Field(ge=0.0)] = 0.0
    priority: Priority = Priority.MEDIUM
    release: tuple[str, ...] = ("start",)
    target_present: bool = True

    @field_validator("robots", mode="before")
    @classmethod
    def _team(cls, v: Any) -> TeamSize:
        return parse_team_size(v)

    @field_validator("skills")
    @classmethod
    def _skills(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if not v:
            raise ValueError("a task needs at least one skill")
        if len(set(v)) != len(v):
            raise ValueError(f"skill listed twice: {list(v)}")
        return v

    @field_validator("release", mode="before")
    @classmethod
    def _release(cls, v: Any) -> tuple[str, ...]:
        conds = (v,) if isinstance(v, str) else tuple(v) if isinstance(v, list | tuple) else None
        if not conds:
            raise ValueError("release must be a condition or a list of conditions")
        for c in conds:
            ok = isinstance(c, str) and (
                c == "start"
                or re.fullmatch(r"(found|completed|released):" + _ID[1:-1], c) is not None
                or re.fullmatch(r"t=\d+(\.\d+)?", c) is not None)
            if not ok:
                raise ValueError(
                    f"release must be 'start', 't=SECONDS', 'found:TASK', 'completed:TASK' or "
                    f"'released:TASK' (or a list of them, all required), not {c!r}")
        if "start" in conds and len(conds) > 1:
            raise ValueError("'start' cannot be combined with other release conditions")
        return conds

    @property
    def at_start(self) -> bool:
        return self.release == ("start",)

    def release_dependencies(self) -> tuple[str, ...]:
        """Task ids this task's release waits on."""
        return tuple(c.partition(":")[2] for c in self.release if ":" in c)

    @property
    def is_multi(self) -> bool:
        return self.robots.is_multi


class Box(Frozen):
    """An axis-aligned obstacle in inches; `known: false` obstacles are found by sensing."""

    min: Point
    max: Point
    known: bool = True
    appears_at: Annotated[float, Field(ge=0.0)] = 0.0

    @model_validator(mode="after")
    def _ordered(self) -> Box:
        if not (self.min[0] < self.max[0] and self.min[1] < self.max[1]):
            raise ValueError(f"obstacle min {self.min} must be below max {self.max}")
        return self


class MapSpec(Frozen):
    bounds: tuple[Point, Point] = ((-30.0, -30.0), (30.0, 30.0))
    resolution: Annotated[float, Field(gt=0.0)] = 1.0
    obstacles: tuple[Box, ...] = ()

    @model_validator(mode="after")
    def _bounds(self) -> MapSpec:
        (x0, y0), (x1, y1) = self.bounds
        if not (x0 < x1 and y0 < y1):
            raise ValueError("map bounds must be [[xmin, ymin], [xmax, ymax]]")
        return self


class Fault(Frozen):
    """Something that happens to the world at a given mission time (Sec. 8.6, 9.4, 9.5).

    robot_failure: `robot` stops for good; skill_degradation: `robot`'s `skill` condition drops
    to `condition`; obstacle: `obstacle` appears (unknown to the robots until sensed); crash:
    `robot`'s computer dies (its agents with it, its body stops where it is, and it says
    nothing more: in `bnmrta launch` its process is killed).

    >>> Fault(at=5, kind="crash", robot="R1").robot
    'R1'
    """

    at: Annotated[float, Field(ge=0.0)]
    kind: Literal["robot_failure", "skill_degradation", "obstacle", "crash"]
    robot: str | None = None
    skill: str | None = None
    condition: Annotated[float, Field(ge=0.0, le=1.0)] | None = None
    obstacle: Box | None = None

    @model_validator(mode="after")
    def _fields(self) -> Fault:
        need = {"robot_failure": ("robot",), "skill_degradation": ("robot", "skill", "condition"),
                "obstacle": ("obstacle",), "crash": ("robot",)}[self.kind]
        for name in need:
            if getattr(self, name) is None:
                raise ValueError(f"a {self.kind} fault needs {name!r}")
        return self


class NetworkSpec(Frozen):
    """The simulated network between robots: latency and what it loses or repeats."""

    delay: Annotated[float, Field(ge=0.0)] = 0.005
    jitter: Annotated[float, Field(ge=0.0)] = 0.0
    drop: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    duplicate: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0


class WorldSpec(Frozen):
    """Simulated-world parameters that are not per robot."""

    detect_probability: Annotated[float, Field(ge=0.0, le=1.0)] = 1.0
    detect_time: Annotated[float, Field(ge=0.0)] = 3.0
    tick: Annotated[float, Field(gt=0.0)] = 0.25
    bid_timeout: Annotated[float, Field(gt=0.0)] = 1.0
    time_limit: Annotated[float, Field(gt=0.0)] = 3600.0


SystemKind = Literal["centralized", "decentralized", "distributed"]


class SystemSpec(Frozen):
    """The MRS set-up of Chapter 7: who may run the auction.

    centralized: a fixed auctioneer on `controller`; decentralized: `teams` with their `leaders`,
    the auctioneer chosen among the leaders; distributed: every robot may run the auction, the
    auctioneer is elected (and re-elected when it fails).
    """

    kind: SystemKind = "distributed"
    controller: str | None = None
    teams: dict[str, tuple[str, ...]] = Field(default_factory=dict)
    leaders: dict[str, str] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _shape(self) -> SystemSpec:
        if self.kind == "centralized" and self.controller is None:
            raise ValueError("a centralized system needs a controller")
        if self.kind == "decentralized":
            if not self.teams:
                raise ValueError("a decentralized system needs teams")
            for team in self.teams:
                if team not in self.leaders:
                    raise ValueError(f"team {team!r} has no leader")
            for team, leader in self.leaders.items():
                if leader not in self.teams.get(team, ()):
                    raise ValueError(f"leader {leader!r} is not in team {team!r}")
        return self


def _system(v: Any) -> Any:
    return {"kind": v} if isinstance(v, str) else v


class Mission(Frozen):
    """A team, its tasks and the rules: everything the MRTA process needs to start.

    The whole mission is checked at once, so a task can only name robots and skills it has:

    >>> m = Mission(robots=[Robot(id="R1", skills=("driving",), battery=3.3, position=(0, 0))],
    ...             tasks=[Task(id="T1", skills=("driving",), target=(6, 8)),
    ...                    Task(id="T2", skills=("driving",), target=(0, 5), release="t=4")])
    >>> [t.id for t in m.released_at_start], m.threshold, m.cpts
    (['T1'], 0.05, 'expert')
    >>> m.robot("R1").battery
    3.3
    """

    name: str = "mission"
    threshold: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.05
    robots: tuple[Robot, ...]
    tasks: tuple[Task, ...]
    cpts: str = "expert"
    skills: tuple[str, ...] | None = None
    map: MapSpec | None = None
    #: Travel seconds per robot and task from the robot's *start position*, overriding the
    #: planner there (once a robot has moved, the planner gives its costs).
    costs: dict[str, dict[str, Annotated[float, Field(ge=0.0)]]] = Field(default_factory=dict)
    system: SystemSpec = SystemSpec()
    faults: tuple[Fault, ...] = ()
    network: NetworkSpec = NetworkSpec()
    world: WorldSpec = WorldSpec()
    seed: int = 0
    extra: dict[str, Any] = Field(default_factory=dict)

    @field_validator("system", mode="before")
    @classmethod
    def _sys(cls, v: Any) -> Any:
        return _system(v)

    @model_validator(mode="after")
    def _consistent(self) -> Mission:
        if not self.robots:
            raise ValueError("a mission needs at least one robot")
        rids = [r.id for r in self.robots]
        tids = [t.id for t in self.tasks]
        for kind, ids in (("robot", rids), ("task", tids)):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            if dup:
                raise ValueError(f"duplicate {kind} id {dup[0]!r}")
        known = set(self.skills) if self.skills is not None else None
        have = {s for r in self.robots for s in r.skills}
        catalogue = known if known is not None else have | set(BUILTIN_SKILLS)
        for r in self.robots:
            for s in r.skills:
                if known is not None and s not in known:
                    raise ValueError(f"robot {r.id}: unknown skill {s!r}")
        for t in self.tasks:
            for s in t.skills:
                if s not in catalogue:
                    raise ValueError(f"task {t.id}: unknown skill {s!r}")
            if t.robots.all_with is not None and t.robots.all_with not in catalogue:
                raise ValueError(f"task {t.id}: unknown skill {t.robots.all_with!r} in robots")
            for dep in t.release_dependencies():
                if dep not in tids:
                    raise ValueError(f"task {t.id}: release names unknown task {dep!r}")
        sysids = ([self.system.controller] if self.system.controller else []) + [
            r for team in self.system.teams.values() for r in team]
        for rid in sysids:
            if rid not in rids:
                raise ValueError(f"system: unknown robot {rid!r}")
        for f in self.faults:
            if f.robot is not None and f.robot not in rids:
                raise ValueError(f"faults: unknown robot {f.robot!r}")
            if f.robot is not None and f.skill is not None and f.skill not in self.robot(
                    f.robot).skills:
                raise ValueError(f"faults: robot {f.robot} has no skill {f.skill!r}")
        for rid, row in self.costs.items():
            if rid not in rids:
                raise ValueError(f"costs: unknown robot {rid!r}")
            for tid in row:
                if tid not in tids:
                    raise ValueError(f"costs.{rid}: unknown task {tid!r}")
        return self

    def robot(self, rid: str) -> Robot:
        for r in self.robots:
            if r.id == rid:
                return r
        raise KeyError(rid)

    def task(self, tid: str) -> Task:
        for t in self.tasks:
            if t.id == tid:
                return t
        raise KeyError(tid)

    @property
    def released_at_start(self) -> tuple[Task, ...]:
        return tuple(t for t in self.tasks if t.at_start)
