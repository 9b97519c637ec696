"""Domain types: robots, tasks, maps and missions.

These are frozen pydantic models, so one definition both validates what users write (the mission
file is only a serialisation of `Mission`) and serves the core as plain immutable values. Nothing
here reads files; `bnmrta.io.mission_file` does that.

Types are strict where a file could be misread: a number is an int or a float (never the string
"0.05", never a boolean), finite; a boolean is `true` or `false` (never "yes"); coordinates lie
within `COORDINATE_LIMIT`. Lists stand for tuples and strings for enums as usual. Validation is
linear in the number of robots, tasks and obstacles; `Mission.check_geometry` is linear in the
planning grid's lattice too, which the file loader bounds first (`bnmrta.limits`).
"""

from __future__ import annotations

import math
import re
import uuid
from collections import Counter
from collections.abc import Collection, Iterable, Sequence
from enum import StrEnum
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    TypeAdapter,
    field_validator,
    model_validator,
)

#: The largest |coordinate| (inches, about 25 km) a mission may name: far beyond any map the grid
#: planner can hold, and small enough that no arithmetic on coordinates overflows.
COORDINATE_LIMIT = 1e6
#: The largest team size and `other_tasks` count: any more is surely a typo, and it keeps the
#: solvers' integer arithmetic far from overflow.
MAX_COUNT = 1_000_000
#: The most skills one task may need: its network's G table has 2^(skills + 2) entries.
MAX_TASK_SKILLS = 12
#: Seeds are non-negative and fit a signed 64-bit integer (they are stored in SQLite).
MAX_SEED = 2**63 - 1
#: The margin (inches) of the open area planned over when a mission has no map.
OPEN_AREA_PAD = 5.0


def _coordinate(v: float) -> float:
    if not -COORDINATE_LIMIT <= v <= COORDINATE_LIMIT:
        raise ValueError(f"coordinate {v:g} is outside +-{COORDINATE_LIMIT:g} inches")
    return v


#: An int or a float, never a string or a boolean; finite (the models forbid inf and nan).
Number = Annotated[float, Strict()]
#: An int, never a float, a string or a boolean.
Whole = Annotated[int, Strict()]
#: true or false, never "yes" or 1.
Flag = Annotated[bool, Strict()]
Coordinate = Annotated[float, Strict(), AfterValidator(_coordinate)]
Point = tuple[Coordinate, Coordinate]


class FieldError(ValueError):
    """A validation error of a model validator that knows which field is wrong: `loc` is the path
    below the model being validated (the loader turns it into `tasks[T1].target`)."""

    def __init__(self, loc: tuple[str | int, ...], message: str) -> None:
        super().__init__(message)
        self.loc = loc

#: Skills every mission knows without declaring them (the thesis's four); a mission may declare
#: its own catalogue with `skills:`.
BUILTIN_SKILLS: tuple[str, ...] = ("driving", "camera", "arm", "sensor")

_ID = r"^[A-Za-z_][A-Za-z0-9_.\-]*$"
_SKILL = r"^[a-z][a-z0-9_\-]*$"

#: The Selection Stage's shipped allocators (`allocation:`); the names `bnmrta.allocation.SOLVERS`
#: implements them under.
ALLOCATORS: tuple[str, ...] = ("exact", "ga", "greedy", "auction", "cbba")
#: The shipped rate models (`rates:`): the task networks with the mission's table set, a
#: travel-cost-only score (a cost-based dispatcher) and a random score (docs/evaluation.md).
RATE_MODELS: tuple[str, ...] = ("networks", "cost", "random")
#: A researcher's own allocator or rate model: `package.module:function`.
PLUGIN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*")


def check_policy_name(value: str, shipped: tuple[str, ...], what: str) -> str:
    """A shipped name or a plug-in's `module:function` (whether it imports is checked where
    plug-ins are loaded, `bnmrta.evaluation.policies`)."""
    if value in shipped or PLUGIN.fullmatch(value):
        return value
    raise ValueError(f"unknown {what} {value!r}: choose {', '.join(shipped)} or give a plug-in "
                     f"as module:function")


#: An allocator's name as files give it (`allocation:` of a mission or a campaign's policy).
AllocatorName = Annotated[str, AfterValidator(
    lambda v: check_policy_name(v, ALLOCATORS, "allocator"))]
#: A rate model's name as files give it (`rates:`).
RateModelName = Annotated[str, AfterValidator(
    lambda v: check_policy_name(v, RATE_MODELS, "rate model"))]


class Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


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
    other_tasks: Annotated[Whole, Field(ge=0, le=MAX_COUNT)] = 0
    skills: tuple[Annotated[str, Field(pattern=_SKILL)], ...]
    skill_condition: dict[str, Annotated[Number, Field(ge=0.0, le=1.0)]] = Field(
        default_factory=dict
    )
    battery: Annotated[Number, Field(gt=0.0, lt=100.0)]
    position: Point
    speed: Annotated[Number, Field(gt=0.0)] = 2.0
    failed: Flag = False
    failed_skills: tuple[str, ...] = ()
    sensor_range: Annotated[Number, Field(ge=0.0)] = 6.0
    battery_drain: Annotated[Number, Field(ge=0.0)] = 0.0005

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


def skill_works(robot: Robot, skill: str) -> bool:
    """Can `robot` still use `skill`: a working robot that has it, not failed and not degraded
    to nothing. This is who an `all:SKILL` team takes (a camera that died takes its robot out
    of "every robot with a camera").

    >>> r = Robot(id="R1", skills=("driving", "camera"), battery=3.3, position=(0, 0))
    >>> skill_works(r, "camera"), skill_works(r.model_copy(update={
    ...     "skill_condition": {"camera": 0.0}}), "camera")
    (True, False)
    """
    return (robot.working and skill in robot.skills and not robot.skill_failed(skill)
            and robot.skill_condition.get(skill, 1.0) > 0.0)


class TeamSize(Frozen):
    """How many robots a task takes: exactly `count`, or every working robot with `all_with`."""

    count: Whole | None = None
    all_with: str | None = None

    @model_validator(mode="after")
    def _one_of(self) -> TeamSize:
        if (self.count is None) == (self.all_with is None):
            raise ValueError("give either a robot count or all:SKILL")
        if self.count is not None and self.count < 1:
            raise ValueError("a task needs at least one robot")
        if self.count is not None and self.count > MAX_COUNT:
            raise ValueError(f"a task may need at most {MAX_COUNT:,} robots")
        return self

    @property
    def is_multi(self) -> bool:
        return self.all_with is not None or (self.count or 0) > 1

    def __str__(self) -> str:
        return f"all:{self.all_with}" if self.all_with else str(self.count)


def parse_team_size(value: Any) -> TeamSize:
    """Accept `1`, `3` or `"all:camera"` as the mission file writes them (a count is a number,
    never the string "3")."""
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
    work_time: Annotated[Number, Field(ge=0.0)] = 0.0
    priority: Priority = Priority.MEDIUM
    release: tuple[str, ...] = ("start",)
    target_present: Flag = True

    @field_validator("robots", mode="before")
    @classmethod
    def _team(cls, v: Any) -> TeamSize:
        return parse_team_size(v)

    @field_validator("skills")
    @classmethod
    def _skills(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if not v:
            raise ValueError("a task needs at least one skill")
        if len(v) > MAX_TASK_SKILLS:
            raise ValueError(f"a task may need at most {MAX_TASK_SKILLS} skills (its G table "
                             f"has 2^(skills + 2) entries), not {len(v)}")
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
                or (re.fullmatch(r"t=[0-9]+(\.[0-9]+)?", c) is not None
                    and math.isfinite(float(c[2:]))))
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
    known: Flag = True
    appears_at: Annotated[Number, Field(ge=0.0)] = 0.0

    @property
    def on_start_map(self) -> bool:
        """On the robots' map from the start (what the planner's grid blocks)."""
        return self.known and self.appears_at == 0.0

    @model_validator(mode="after")
    def _ordered(self) -> Box:
        if not (self.min[0] < self.max[0] and self.min[1] < self.max[1]):
            raise ValueError(f"obstacle min {self.min} must be below max {self.max}")
        return self


class MapSpec(Frozen):
    """The planner's map: one lattice point every `resolution` inches over `bounds`."""

    bounds: tuple[Point, Point] = ((-30.0, -30.0), (30.0, 30.0))
    resolution: Annotated[Number, Field(gt=0.0)] = 1.0
    obstacles: tuple[Box, ...] = ()

    @model_validator(mode="after")
    def _bounds(self) -> MapSpec:
        (x0, y0), (x1, y1) = self.bounds
        if not (x0 < x1 and y0 < y1):
            raise FieldError(("bounds",), "map bounds must be [[xmin, ymin], [xmax, ymax]]")
        return self

    @property
    def lattice_size(self) -> float:
        """Lattice points of the planner's grid (a float: for a typo it may be astronomical)."""
        return lattice_points(self.bounds, self.resolution)

    @property
    def lattice_shape(self) -> tuple[int, int]:
        """Lattice points per axis, as `bnmrta.world.grid.Grid` lays them out."""
        (x0, y0), (x1, y1) = self.bounds
        return (round((x1 - x0) / self.resolution) + 1, round((y1 - y0) / self.resolution) + 1)

    def lattice_cells(self, points: Sequence[Point]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The planner's lattice point of each point (nearest, as `Grid.cell` rounds) and whether
        the point lies within the bounds (with `Grid.cell`'s 1e-9 tolerance)."""
        (x0, y0), (x1, y1) = self.bounds
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        inside = ((p[:, 0] >= x0 - 1e-9) & (p[:, 0] <= x1 + 1e-9)
                  & (p[:, 1] >= y0 - 1e-9) & (p[:, 1] <= y1 + 1e-9))
        nx, ny = self.lattice_shape
        i = np.clip(np.rint((p[:, 0] - x0) / self.resolution), 0, nx - 1).astype(np.int64)
        j = np.clip(np.rint((p[:, 1] - y0) / self.resolution), 0, ny - 1).astype(np.int64)
        return i, j, inside

    def start_blocked(self) -> np.ndarray | None:
        """Which lattice points the obstacles on the start map block, marked as `Grid` marks
        them (every point inside a box or on its boundary); None when there are none.

        Each box is added to a 2-D difference array, so the cost is one pass over the lattice
        however many boxes overlap."""
        boxes = [b for b in self.obstacles if b.on_start_map]
        if not boxes:
            return None
        (x0, y0) = self.bounds[0]
        res = self.resolution
        nx, ny = self.lattice_shape
        lo = np.array([b.min for b in boxes], dtype=np.float64)
        hi = np.array([b.max for b in boxes], dtype=np.float64)
        i0 = np.maximum(np.ceil((lo[:, 0] - x0) / res - 1e-9), 0).astype(np.int64)
        i1 = np.minimum(np.floor((hi[:, 0] - x0) / res + 1e-9), nx - 1).astype(np.int64)
        j0 = np.maximum(np.ceil((lo[:, 1] - y0) / res - 1e-9), 0).astype(np.int64)
        j1 = np.minimum(np.floor((hi[:, 1] - y0) / res + 1e-9), ny - 1).astype(np.int64)
        keep = (i0 <= i1) & (j0 <= j1)
        i0, i1, j0, j1 = i0[keep], i1[keep], j0[keep], j1[keep]
        diff = np.zeros((nx + 1, ny + 1), dtype=np.int64)
        np.add.at(diff, (i0, j0), 1)
        np.add.at(diff, (i1 + 1, j0), -1)
        np.add.at(diff, (i0, j1 + 1), -1)
        np.add.at(diff, (i1 + 1, j1 + 1), 1)
        covered: np.ndarray = diff.cumsum(axis=0).cumsum(axis=1)[:nx, :ny] > 0
        return covered


def lattice_points(bounds: tuple[Point, Point], resolution: float) -> float:
    """Lattice points of the planner's grid over `bounds` (a float: it may be astronomical)."""
    (x0, y0), (x1, y1) = bounds
    total = 1.0
    for span in (x1 - x0, y1 - y0):
        steps = span / resolution
        total *= float(round(steps) + 1) if steps < 1e15 else steps + 1.0
    return total


class Fault(Frozen):
    """Something that happens to the world at a given mission time (Sec. 8.6, 9.4, 9.5).

    robot_failure: `robot` stops for good; skill_degradation: `robot`'s `skill` condition drops
    to `condition`; obstacle: `obstacle` appears (unknown to the robots until sensed); crash:
    `robot`'s computer dies (its agents with it, its body stops where it is, and it says
    nothing more: in `bnmrta launch` its process is killed).

    >>> Fault(at=5, kind="crash", robot="R1").robot
    'R1'
    """

    at: Annotated[Number, Field(ge=0.0)]
    kind: Literal["robot_failure", "skill_degradation", "obstacle", "crash"]
    robot: str | None = None
    skill: str | None = None
    condition: Annotated[Number, Field(ge=0.0, le=1.0)] | None = None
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

    delay: Annotated[Number, Field(ge=0.0)] = 0.005
    jitter: Annotated[Number, Field(ge=0.0)] = 0.0
    drop: Annotated[Number, Field(ge=0.0, le=1.0)] = 0.0
    duplicate: Annotated[Number, Field(ge=0.0, le=1.0)] = 0.0


WorldModel = Literal["nominal", "uncertain", "truth"]


def skill_value(values: dict[str, float], skill: str, default: float) -> float:
    """`values[skill]`, else `values["*"]`, else `default`.

    >>> skill_value({"*": 0.1, "driving": 0.2}, "camera", 0.5)
    0.1
    """
    return values.get(skill, values.get("*", default))


def _skill_keys(v: dict[str, float]) -> dict[str, float]:
    for key in v:
        if key != "*" and re.fullmatch(_SKILL, key) is None:
            raise ValueError(f"{key!r} is neither a skill name nor '*'")
    return v


Probability = Annotated[Number, Field(ge=0.0, le=1.0)]
Rate = Annotated[Number, Field(ge=0.0)]
#: A probability per skill name; the key ``*`` holds the value of every skill not named.
SkillValues = Annotated[dict[str, Probability], AfterValidator(_skill_keys)]
SkillRates = Annotated[dict[str, Rate], AfterValidator(_skill_keys)]


class StallRate(Frozen):
    """The hazard per inch driven that the drive stalls for good, by driving condition."""

    good: Rate = 0.0002
    bad: Rate = 0.005


class DetectionRate(Frozen):
    """The rate per second of looking at which the camera spots a target that is there:
    P(detect within t) = 1 - exp(-rate * t), by camera condition."""

    good: Rate = 1.0
    bad: Rate = 0.2


class UseFailure(Frozen):
    """P(one use of a skill fails), per skill, in each condition (uncertain world)."""

    good: SkillValues = Field(default_factory=lambda: {"*": 0.02})
    bad: SkillValues = Field(default_factory=lambda: {"*": 0.3})


class ConditionSpec(Frozen):
    """The hidden skill conditions of the uncertain world: drawn once per mission per robot
    and skill (Bad with probability `p_bad`), each use then failing as `use_failure` says."""

    p_bad: SkillValues = Field(default_factory=lambda: {"*": 0.1, "driving": 0.2})
    use_failure: UseFailure = UseFailure()


class BatterySpec(Frozen):
    """How the uncertain world drains batteries and browns robots out (volts, seconds).

    Besides each robot's `battery_drain` per inch driven: `work_drain` volts per second of
    work (looking with the camera, carrying with the arm) and `use_drain` volts per use of a
    skill. Below `brownout_voltage` a robot browns out (fails) at a rate per second that grows
    linearly from 0 to `brownout_rate` at `min_voltage`; at `min_voltage` it fails.
    """

    work_drain: Rate = 0.002
    use_drain: SkillRates = Field(
        default_factory=lambda: {"*": 0.0, "arm": 0.01, "camera": 0.002})
    brownout_voltage: Annotated[Number, Field(gt=0.0)] = 2.5
    brownout_rate: Rate = 0.05
    min_voltage: Annotated[Number, Field(gt=0.0)] = 2.0

    @model_validator(mode="after")
    def _levels(self) -> BatterySpec:
        if self.brownout_voltage < self.min_voltage:
            raise ValueError("brownout_voltage must not be below min_voltage")
        return self


class FaultRates(Frozen):
    """Faults that arrive at random (Poisson processes, per second of mission time)."""

    robot_failure: Rate = 1e-4          # per robot
    skill_degradation: Rate = 2e-4      # per robot and skill: the condition becomes Bad
    obstacle: Rate = 0.0                # per mission: a box at a random free place
    obstacle_size: tuple[Annotated[Number, Field(gt=0.0, le=COORDINATE_LIMIT)],
                         Annotated[Number, Field(gt=0.0, le=COORDINATE_LIMIT)]] = (3.0, 3.0)


class EstimatorSpec(Frozen):
    """How robots estimate their own skill conditions from what they observe.

    `enabled` None: on in the uncertain world, off otherwise (the nominal world's self-test
    reports conditions). `target_prior` is the P(target present) a robot assumes when a look
    finds nothing; `report_step` the change of an estimate worth filing in the KB.
    """

    enabled: Flag | None = None
    target_prior: Annotated[Number, Field(gt=0.0, lt=1.0)] = 0.5
    report_step: Annotated[Number, Field(gt=0.0, lt=1.0)] = 0.02


class WorldSpec(Frozen):
    """Simulated-world parameters that are not per robot (docs/world.md).

    `model` says how outcomes arise: ``nominal`` (the thesis's nearly deterministic world, the
    default), ``uncertain`` (hidden conditions, per-use failures, stalls, battery brown-outs,
    looking that takes time, random faults; the fields below) or ``truth`` (each attempt's
    outcome drawn from the table set `truth_cpts` used as the generative model).
    """

    model: WorldModel = "nominal"
    detect_probability: Annotated[Number, Field(ge=0.0, le=1.0)] = 1.0
    detect_time: Annotated[Number, Field(ge=0.0)] = 3.0
    #: At least 10 ms: a finer tick only multiplies the simulated events.
    tick: Annotated[Number, Field(ge=0.01)] = 0.25
    bid_timeout: Annotated[Number, Field(gt=0.0)] = 1.0
    #: how long the auctioneer waits before the MRTA process an operator's request triggers
    #: (0: it starts at once; other triggers wait 0.05 s, so that those close together share
    #: one process)
    request_settle: Annotated[Number, Field(ge=0.0)] = 0.0
    time_limit: Annotated[Number, Field(gt=0.0)] = 3600.0
    conditions: ConditionSpec = ConditionSpec()
    stall: StallRate = StallRate()
    detection_rate: DetectionRate = DetectionRate()
    battery: BatterySpec = BatterySpec()
    fault_rates: FaultRates = FaultRates()
    estimator: EstimatorSpec = EstimatorSpec()
    truth_cpts: str | None = None

    @model_validator(mode="after")
    def _truth(self) -> WorldSpec:
        if self.model == "truth" and not self.truth_cpts:
            raise ValueError("world model 'truth' needs truth_cpts (a table set name or file)")
        return self

    @property
    def estimating(self) -> bool:
        """Whether robots estimate their conditions from observations."""
        return self.model == "uncertain" if self.estimator.enabled is None \
            else self.estimator.enabled


def new_request_id() -> str:
    """A fresh request id (the default of a request that names none)."""
    return f"r{uuid.uuid4().hex[:12]}"


class RequestBase(Frozen):
    """What every run-time request carries: a unique `id`, and `at`, the mission time at which
    a mission file's `requests:` entry is sent (absent in a request sent at run time)."""

    id: Annotated[str, Field(pattern=_ID)] = Field(default_factory=new_request_id)
    at: Annotated[Number, Field(ge=0.0)] | None = None


class AddTask(RequestBase):
    """Add a task to the running mission; `release: start` (the default) means "released when
    received"."""

    op: Literal["add_task"] = "add_task"
    task: Task


class CancelTask(RequestBase):
    """Cancel a task: it is never completed after this, and whoever holds it stops."""

    op: Literal["cancel_task"] = "cancel_task"
    task: Annotated[str, Field(pattern=_ID)]


class SetPriority(RequestBase):
    """Change a task's priority (Rule VI) from the next MRTA process on."""

    op: Literal["set_priority"] = "set_priority"
    task: Annotated[str, Field(pattern=_ID)]
    priority: Priority


class RobotOut(RequestBase):
    """Take a robot out of service: it drops its task and is offered none until returned."""

    op: Literal["robot_out"] = "robot_out"
    robot: Annotated[str, Field(pattern=_ID)]


class RobotIn(RequestBase):
    """Return a robot to service."""

    op: Literal["robot_in"] = "robot_in"
    robot: Annotated[str, Field(pattern=_ID)]


Request = Annotated[AddTask | CancelTask | SetPriority | RobotOut | RobotIn,
                    Field(discriminator="op")]
"""A run-time request, told apart by its `op`."""

REQUEST_OPS: tuple[str, ...] = ("add_task", "cancel_task", "set_priority", "robot_out",
                                "robot_in")

_REQUEST: TypeAdapter[Request] = TypeAdapter(Request)


def validate_request(doc: Any) -> Request:
    """A request from its JSON form (pydantic's `ValidationError` when it is not one).

    >>> validate_request({"op": "robot_in", "robot": "R4", "id": "in-4"})
    RobotIn(id='in-4', at=None, op='robot_in', robot='R4')
    """
    return _REQUEST.validate_python(doc)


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
    threshold: Annotated[Number, Field(ge=0.0, lt=1.0)] = 0.05
    robots: tuple[Robot, ...]
    tasks: tuple[Task, ...]
    cpts: str = "expert"
    #: the Selection Stage's allocator (`ALLOCATORS` or a plug-in `module:function`)
    allocation: AllocatorName = "exact"
    #: the model the robots compute their bids with (`RATE_MODELS` or a plug-in)
    rates: RateModelName = "networks"
    skills: tuple[str, ...] | None = None
    map: MapSpec | None = None
    #: Travel seconds per robot and task from the robot's *start position*, overriding the
    #: planner there (once a robot has moved, the planner gives its costs).
    costs: dict[str, dict[str, Annotated[Number, Field(ge=0.0)]]] = Field(default_factory=dict)
    system: SystemSpec = SystemSpec()
    faults: tuple[Fault, ...] = ()
    #: run-time requests sent at their `at` (simulation and the live world: tests, replays)
    requests: tuple[Request, ...] = ()
    network: NetworkSpec = NetworkSpec()
    world: WorldSpec = WorldSpec()
    seed: Annotated[Whole, Field(ge=0, le=MAX_SEED)] = 0
    extra: dict[str, Any] = Field(default_factory=dict)

    @field_validator("system", mode="before")
    @classmethod
    def _sys(cls, v: Any) -> Any:
        return _system(v)

    @field_validator("requests", mode="before")
    @classmethod
    def _request_ids(cls, v: Any) -> Any:
        """A scheduled request without an id gets `scheduled-N` (N its place in the list), so
        a mission file names the same requests every time it is loaded."""
        if isinstance(v, list | tuple):
            return [{**r, "id": f"scheduled-{i + 1}"} if isinstance(r, dict) and "id" not in r
                    else r for i, r in enumerate(v)]
        return v

    @model_validator(mode="after")
    def _consistent(self) -> Mission:
        """Cross-field rules, in one pass over each collection (sets and dicts, no scans)."""
        if not self.robots:
            raise FieldError(("robots",), "a mission needs at least one robot")
        if not self.tasks:
            raise FieldError(("tasks",), "a mission needs at least one task (with none there is "
                                         "nothing to allocate, and no run could fail)")
        rids = _unique_ids("robots", [r.id for r in self.robots])
        tids = _unique_ids("tasks", [t.id for t in self.tasks])
        known = set(self.skills) if self.skills is not None else None
        catalogue = self.skill_catalogue()
        if known is not None:
            for i, r in enumerate(self.robots):
                for s in r.skills:
                    if s not in known:
                        raise FieldError(("robots", i, "skills"),
                                         f"robot {r.id}: unknown skill {s!r}")
        for i, t in enumerate(self.tasks):
            for s in t.skills:
                if s not in catalogue:
                    raise FieldError(("tasks", i, "skills"), f"task {t.id}: unknown skill {s!r}")
            if t.robots.all_with is not None and t.robots.all_with not in catalogue:
                raise FieldError(("tasks", i, "robots"),
                                 f"task {t.id}: unknown skill {t.robots.all_with!r} in robots")
            for dep in t.release_dependencies():
                if dep not in tids:
                    raise FieldError(("tasks", i, "release"),
                                     f"task {t.id}: release names unknown task {dep!r}")
        _check_release_cycles(self.tasks, tids)
        if self.system.controller is not None and self.system.controller not in rids:
            raise FieldError(("system", "controller"),
                             f"system: unknown robot {self.system.controller!r}")
        for team, members in self.system.teams.items():
            for rid in members:
                if rid not in rids:
                    raise FieldError(("system", "teams", team), f"system: unknown robot {rid!r}")
        for k, f in enumerate(self.faults):
            if f.robot is not None and f.robot not in rids:
                raise FieldError(("faults", k, "robot"), f"faults: unknown robot {f.robot!r}")
            if f.robot is not None and f.skill is not None and f.skill not in \
                    self.robots[rids[f.robot]].skills:
                raise FieldError(("faults", k, "skill"),
                                 f"faults: robot {f.robot} has no skill {f.skill!r}")
        for rid, row in self.costs.items():
            if rid not in rids:
                raise FieldError(("costs", rid), f"costs: unknown robot {rid!r}")
            for tid in row:
                if tid not in tids:
                    raise FieldError(("costs", rid, tid), f"costs.{rid}: unknown task {tid!r}")
        self._check_requests()
        return self

    def _check_requests(self) -> None:
        """Scheduled requests: each has a time, ids are unique, and each is valid against the
        mission and the tasks added before it (in time, then list order). Where an added task
        lies is `check_geometry`'s."""
        _unique_ids("requests", [r.id for r in self.requests])
        known = {t.id for t in self.tasks}
        order = sorted(range(len(self.requests)), key=lambda i: (self.requests[i].at or 0.0, i))
        for i in order:
            req = self.requests[i]
            if req.at is None:
                raise FieldError(("requests", i, "at"),
                                 "a scheduled request needs 'at' (mission seconds)")
            problem = request_problem(req, self, known, geometry=False)
            if problem is not None:
                raise FieldError(("requests", i, *problem[0].split(".")), problem[1])
            if isinstance(req, AddTask):
                known.add(req.task.id)

    def skill_catalogue(self) -> set[str]:
        """The skills a task may name: the mission's `skills:` catalogue, else every skill a
        robot has and the thesis's four."""
        if self.skills is not None:
            return set(self.skills)
        return {s for r in self.robots for s in r.skills} | set(BUILTIN_SKILLS)

    @property
    def scheduled_tasks(self) -> tuple[Task, ...]:
        """The tasks that the mission file's scheduled `add_task` requests add."""
        return tuple(r.task for r in self.requests if isinstance(r, AddTask))

    def check_geometry(self) -> None:
        """Raise `FieldError` unless every robot, target and delivery point lies on the planner's
        grid and outside the obstacles of the start map, so that no path planning fails on the
        file's data. The loader checks this for every file; a mission built in code may place
        things anywhere (the world then reports what cannot be reached). It marks the obstacles
        on the planning grid's lattice: bound `planning_map().lattice_size` first."""
        points: list[Point] = []
        where: list[tuple[str | int, ...]] = []
        for i, r in enumerate(self.robots):
            points.append(r.position)
            where.append(("robots", i, "position"))
        for i, t in enumerate(self.tasks):
            points.append(t.target)
            where.append(("tasks", i, "target"))
            if t.deliver_to is not None:
                points.append(t.deliver_to)
                where.append(("tasks", i, "deliver_to"))
        for i, req in enumerate(self.requests):
            if isinstance(req, AddTask):
                points.append(req.task.target)
                where.append(("requests", i, "task", "target"))
                if req.task.deliver_to is not None:
                    points.append(req.task.deliver_to)
                    where.append(("requests", i, "task", "deliver_to"))
        spec = self.planning_map()
        ci, cj, inside = spec.lattice_cells(points)
        if not inside.all():
            k = int(np.argmin(inside))
            raise FieldError(where[k], f"{list(points[k])} is outside the map bounds "
                                       f"{[list(b) for b in spec.bounds]}")
        blocked = spec.start_blocked()
        if blocked is None:
            return
        hit = blocked[ci, cj]
        if hit.any():
            k = int(np.argmax(hit))
            raise FieldError(where[k], f"{list(points[k])} lies inside a known obstacle (on the "
                                       f"planner's grid at resolution {spec.resolution:g})")

    def planning_map(self) -> MapSpec:
        """The map the planner's grid covers: the mission's, or the open area around it."""
        if self.map is not None:
            return self.map
        return MapSpec.model_construct(bounds=self.open_area_bounds(), resolution=1.0,
                                       obstacles=())

    def open_area_bounds(self) -> tuple[Point, Point]:
        """The area planned over when the mission has no map: robots, targets and delivery
        points (those of the scheduled task additions included) with a margin of
        `OPEN_AREA_PAD` inches, on whole inches (`bnmrta.world.grid.mission_grid` plans on it)."""
        tasks = (*self.tasks, *self.scheduled_tasks)
        points = [r.position for r in self.robots] + [t.target for t in tasks] + [
            t.deliver_to for t in tasks if t.deliver_to is not None]
        xs, ys = [p[0] for p in points], [p[1] for p in points]
        return ((math.floor(min(xs) - OPEN_AREA_PAD), math.floor(min(ys) - OPEN_AREA_PAD)),
                (math.ceil(max(xs) + OPEN_AREA_PAD), math.ceil(max(ys) + OPEN_AREA_PAD)))

    def _index(self, name: str, items: tuple[Any, ...]) -> dict[str, Any]:
        """Id -> item, built once per tuple (a `model_copy` with new robots gets a new one)."""
        cached = self.__dict__.get(name)
        if cached is None or cached[0] is not items:
            cached = (items, {x.id: x for x in items})
            self.__dict__[name] = cached
        index: dict[str, Any] = cached[1]
        return index

    def robot(self, rid: str) -> Robot:
        """The robot with this id (a dict look-up: callers use it inside loops)."""
        robot: Robot = self._index("_robot_index", self.robots)[rid]
        return robot

    def task(self, tid: str) -> Task:
        """The task with this id (a dict look-up)."""
        task: Task = self._index("_task_index", self.tasks)[tid]
        return task

    @property
    def released_at_start(self) -> tuple[Task, ...]:
        return tuple(t for t in self.tasks if t.at_start)

    def unstaffable_tasks(self) -> list[tuple[int, str]]:
        """(task index, why) of every task no allocation can ever staff: it needs more robots
        than the mission has working, or more than have every skill it needs (a robot without
        a skill the task needs never gets a rate above the threshold from the expert tables).

        Robots are grouped by their skill sets and each distinct task skill set is counted once,
        so this is linear in robots and tasks for any realistic catalogue."""
        working = [r for r in self.robots if r.working]
        by_skills = Counter(frozenset(r.skills) for r in working).most_common()
        with_skill = Counter(s for r in working for s in r.skills)
        memo: dict[frozenset[str], int] = {}

        def staff(need: frozenset[str], n: int) -> int:
            """Working robots with every skill in `need`, counted up to n."""
            if any(with_skill[s] == 0 for s in need):
                return 0
            if need in memo:
                return memo[need]
            total = 0
            for skills, count in by_skills:
                if need <= skills:
                    total += count
            memo[need] = total
            return total

        out: list[tuple[int, str]] = []
        for i, t in enumerate(self.tasks):
            if t.robots.all_with is not None:
                if with_skill[t.robots.all_with] == 0:
                    out.append((i, f"task {t.id} takes every working robot with "
                                   f"{t.robots.all_with!r}, and there is none"))
                continue
            n = t.robots.count or 1
            if n > len(working):
                out.append((i, f"task {t.id} needs {_robots(n)}; the mission has "
                               f"{_robots(len(working))} working"))
                continue
            have = staff(frozenset(t.skills), n)
            if have < n:
                has = "no working robot has" if have == 0 else \
                    f"only {_robots(have)} {'has' if have == 1 else 'have'}"
                out.append((i, f"task {t.id} needs {_robots(n)} with {', '.join(t.skills)}; "
                               f"{has} them"))
        return out


def _check_release_cycles(tasks: Sequence[Task], index: dict[str, int]) -> None:
    """Refuse a task whose release waits, directly or through others, on itself: it could never
    be released, and neither could anything waiting on it. Iterative depth-first search, linear
    in tasks and conditions; the error names the first task of the cycle and the cycle."""
    state = [0] * len(tasks)  # 0 unvisited, 1 on the current path, 2 finished
    for root in range(len(tasks)):
        if state[root]:
            continue
        path = [root]
        stack = [iter(tasks[root].release_dependencies())]
        state[root] = 1
        while stack:
            dep = next(stack[-1], None)
            if dep is None:
                state[path.pop()] = 2
                stack.pop()
                continue
            j = index[dep]
            if state[j] == 1:
                cycle = [tasks[k].id for k in path[path.index(j):]] + [dep]
                raise FieldError(("tasks", j, "release"),
                                 f"{' -> '.join(cycle)} can never be released")
            if state[j] == 0:
                state[j] = 1
                path.append(j)
                stack.append(iter(tasks[j].release_dependencies()))


def _robots(n: int) -> str:
    return f"{n} robot{'' if n == 1 else 's'}"


def _unique_ids(field: str, ids: Iterable[str]) -> dict[str, int]:
    """Id -> position; the first id seen twice is an error naming it."""
    index: dict[str, int] = {}
    kind = field.removesuffix("s")
    for i, ident in enumerate(ids):
        if ident in index:
            raise FieldError((field, i, "id"), f"duplicate {kind} id {ident!r}")
        index[ident] = i
    return index


def _unknown_skill(task: Task, catalogue: Collection[str]) -> str | None:
    """Why a task names a skill outside the catalogue, or None."""
    for s in task.skills:
        if s not in catalogue:
            return f"unknown skill {s!r}"
    if task.robots.all_with is not None and task.robots.all_with not in catalogue:
        return f"unknown skill {task.robots.all_with!r} in robots"
    return None


def request_problem(request: Request, mission: Mission, known_tasks: Collection[str] | None,
                    *, geometry: bool = True) -> tuple[str, str] | None:
    """What is wrong with a request against a mission and the task ids known so far (the
    mission's and those added since): (field, message), or None when it is valid. With
    `geometry`, an added task's points must lie on the planner's grid and outside the known
    obstacles (`Mission.check_geometry` does it for a mission file's).

    `known_tasks` None means that the tasks added at run time are not known here: a task id
    outside the mission is then left for the robots to judge (they know what was added).

    >>> m = Mission.model_validate({"robots": [{"id": "R1", "skills": ["driving"],
    ...     "battery": 3.3, "position": [0, 0]}], "tasks": [{"id": "T1", "skills": ["driving"],
    ...     "target": [3, 4]}]})
    >>> request_problem(RobotOut(robot="R2"), m, None)
    ('robot', "no robot 'R2' in mission 'mission'")
    """
    tasks = {t.id for t in mission.tasks} | set(known_tasks or ())
    if isinstance(request, AddTask):
        return _add_task_problem(request.task, mission, tasks, geometry)
    if isinstance(request, CancelTask | SetPriority):
        if request.task not in tasks and known_tasks is not None:
            return "task", f"no task {request.task!r} in mission {mission.name!r} or added to it"
        return None
    if request.robot not in {r.id for r in mission.robots}:
        return "robot", f"no robot {request.robot!r} in mission {mission.name!r}"
    return None


def _add_task_problem(task: Task, mission: Mission, tasks: Collection[str],
                      geometry: bool) -> tuple[str, str] | None:
    if task.id in tasks:
        return "task.id", f"task {task.id!r} exists already"
    problem = _unknown_skill(task, mission.skill_catalogue())
    if problem is not None:
        return "task.skills" if "in robots" not in problem else "task.robots", problem
    detection = {c.partition(":")[2] for t in mission.tasks for c in t.release
                 if c.startswith("found:")}
    for c in task.release:
        kind, _, dep = c.partition(":")
        if dep and dep not in tasks:
            return "task.release", f"names unknown task {dep!r}"
        if kind == "found" and dep not in detection:
            return "task.release", (f"found:{dep} needs a task the mission searches with "
                                    f"(one another task's found: names)")
    return _placement_problem(task, mission) if geometry else None


def _placement_problem(task: Task, mission: Mission) -> tuple[str, str] | None:
    """An added task's target or delivery point off the planner's grid or in a known
    obstacle (the grid of the start: what the robots plan on)."""
    named = [("target", task.target)] + (
        [("deliver_to", task.deliver_to)] if task.deliver_to is not None else [])
    spec = mission.planning_map()
    ci, cj, inside = spec.lattice_cells([p for _, p in named])
    blocked = spec.start_blocked()
    for k, (name, p) in enumerate(named):
        if not inside[k]:
            return f"task.{name}", (f"{list(p)} is outside the map bounds "
                                    f"{[list(b) for b in spec.bounds]}")
        if blocked is not None and blocked[ci[k], cj[k]]:
            return f"task.{name}", f"{list(p)} lies inside a known obstacle"
    return None
