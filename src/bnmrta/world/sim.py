"""The simulated world: the true state the robots act in, and a `Hardware` for every robot.

Agents never read this state directly. They act and sense only through `World.hardware(robot)`
(the `bnmrta.world.hardware.Hardware` protocol), so what a robot knows of the map, of targets and
of its own faults is what its sensors told it. The world is the ground truth a report compares
against: true poses and batteries, alive flags, skill conditions, every obstacle (the known ones,
the `known: false` ones robots have to sense, and those that appear later), and the targets.

Time is the runtime's: motion advances in ticks of `mission.world.tick` seconds scheduled with
`call_later`, so a discrete-event runtime runs it as fast as the CPU allows and a wall-clock one
in real time. Callbacks are never called from inside the call that was given them: they are
always scheduled (at delay 0 when immediate).

How outcomes arise is `mission.world.model` (docs/world.md). The nominal world (the thesis's)
draws its few random numbers (detection, degraded skills) from one seeded generator in event
order. The uncertain world adds hidden skill conditions, per-use failures, stalls, looking that
takes time, battery brown-outs and random faults (`bnmrta.world.uncertainty`,
`bnmrta.world.faults`), every mechanism on its own stream derived from the seed
(`bnmrta.world.streams`), so two policies run on one mission see the same world. Either way a
run is a function of the mission and its seed.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from bnmrta.core.domain import Box, Mission, Point, Robot, Task
from bnmrta.core.tables import TableSet
from bnmrta.errors import InputError
from bnmrta.io.tables_file import load_tables
from bnmrta.runtime.base import Clock, TimerHandle
from bnmrta.world import faults as _faults
from bnmrta.world.geometry import contains, segment_hits_box, sensed_bounds, sensed_box
from bnmrta.world.grid import Grid, PlanningError, mission_grid
from bnmrta.world.streams import Streams
from bnmrta.world.travel import GridCache
from bnmrta.world.truth import TruthModel
from bnmrta.world.uncertainty import Uncertainty

#: Table 6.9: P(K=Good | J) of a failed robot's driving (docs/reproducing.md §2.6).
FAILED_CONDITION = 0.001
#: Table 6.5: the minimum working voltage; a robot whose battery falls below it fails.
MIN_VOLTAGE = 2.0
#: The side (inches) of the buckets `World._blocking` finds nearby obstacles by, and the most
#: buckets one obstacle may cover (or one look-up span) before the index gives way to a loop.
BUCKET = 4.0
MAX_BUCKETS = 4096
MAX_LOOKUP = 16
#: The skill each hardware call uses (the thesis's skill names, Sec. 9.2.1).
DRIVING, CAMERA, ARM, SENSOR = "driving", "camera", "arm", "sensor"

Done = Callable[[bool], None]


class TrajectoryPoint(NamedTuple):
    """One sample of a robot's true pose: at the start and after every motion tick (a named
    tuple, immutable as ever, made at a third of a frozen dataclass's cost: one a tick)."""

    t: float
    robot: str
    x: float
    y: float


@dataclass(frozen=True)
class WorldEvent:
    """Something that happened in the world, for reports (faults, sensing, targets, blocks).

    Kinds: robot_failure, skill_degradation, obstacle_appeared, obstacle_sensed, blocked,
    skill_malfunction, target_found, target_not_found, target_picked, target_moved,
    target_dropped, refused (a call the robot cannot do: failed, lacks the skill, not at src).
    A robot_failure's `reason` says why: fault (scripted), random, battery, brownout, stall.
    The uncertain world also logs each robot's hidden_conditions at the start (the truth a
    report compares the robots' estimates with) and numbers a skill_malfunction's `use`.
    """

    t: float
    kind: str
    robot: str | None = None
    data: Mapping[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"t": self.t, "kind": self.kind, "robot": self.robot, **dict(self.data)}


@dataclass
class Obstacle:
    """A true obstacle; `known` says whether the planners' initial map has it."""

    index: int
    box: Box
    known: bool
    source: str          # "map" or "fault"
    active: bool


@dataclass
class Target:
    id: str
    position: Point
    carried_by: str | None = None


@dataclass
class _Motion:
    """One drive (or carry) in progress: the remaining waypoints and the next tick's step."""

    waypoints: list[Point]
    on_done: Done
    carrying: str | None = None
    dst: Point | None = None
    replan: bool = False
    step: list[Point] = field(default_factory=list)
    step_len: float = 0.0
    rest: list[Point] = field(default_factory=list)
    step_t0: float = 0.0
    blocked_by: Obstacle | None = None
    timer: TimerHandle | None = None
    active: bool = True
    fail_at: float | None = None     # truth world: inches into the drive where it fails
    driven: float = 0.0
    #: the step's segments found clear when it was planned, and the world's obstacle epoch
    #: then (while no obstacle appeared since, they are clear still)
    clear: tuple[int, set[tuple[Point, Point]]] = field(default_factory=lambda: (-1, set()))


@dataclass
class _Detection:
    point: Point
    on_done: Done
    timer: TimerHandle | None = None
    active: bool = True
    started: float = 0.0
    spotted_after: float | None = None   # uncertain world: seconds until a target is seen
    malfunction: bool = False


@dataclass
class RobotState:
    """A robot's true state. `degraded` holds conditions set by skill_degradation faults."""

    spec: Robot
    position: Point
    battery: float
    alive: bool
    degraded: dict[str, float] = field(default_factory=dict)
    odometer: float = 0.0
    motion: _Motion | None = None
    detections: list[_Detection] = field(default_factory=list)
    uses: dict[str, int] = field(default_factory=dict)     # per skill
    faults: dict[str, int] = field(default_factory=dict)   # failed uses per skill
    brownout: TimerHandle | None = None
    #: `World.diagnostics`' snapshot of the counters above; None once one of them moved
    counters: dict[str, Any] | None = None


def _advance(p: Point, waypoints: Sequence[Point], budget: float
             ) -> tuple[list[Point], list[Point], float]:
    """Walk `budget` inches from `p` along the waypoints: (points passed, rest, length)."""
    pts, cur, used, i = [p], p, 0.0, 0
    while i < len(waypoints) and used < budget - 1e-12:
        nxt = waypoints[i]
        seg = math.dist(cur, nxt)
        if used + seg <= budget + 1e-12:
            cur, used, i = nxt, used + seg, i + 1
        else:
            f = (budget - used) / seg
            cur = (cur[0] + f * (nxt[0] - cur[0]), cur[1] + f * (nxt[1] - cur[1]))
            used = budget
        pts.append(cur)
    return pts, list(waypoints[i:]), used


class World:
    """The true state of a simulated mission.

    `runtime` needs only `now()` and `call_later()`. `rng` is the run's seed (`mission.seed`
    when None) or, for the nominal world only, a generator of its own; the uncertain world's
    streams come from the seed (`seed`, else the integer `rng`, else `mission.seed`).
    `reach` (inches) is how close a robot must be to a point to see or grab the target there,
    and how close a target must be to the point looked at.
    """

    def __init__(self, mission: Mission, runtime: Clock,
                 rng: np.random.Generator | int | None = None, *, reach: float = 3.0,
                 seed: int | None = None, truth_tables: TableSet | None = None,
                 grids: GridCache | None = None) -> None:
        self.mission = mission
        self.clock = runtime
        self.rng = (rng if isinstance(rng, np.random.Generator)
                    else np.random.default_rng(mission.seed if rng is None else rng))
        self.reach = reach
        self.spec = mission.world
        if seed is None:
            seed = rng if isinstance(rng, int) else mission.seed
        self.streams = Streams(seed)
        self.uncertain = (Uncertainty(mission, self.streams)
                          if self.spec.model == "uncertain" else None)
        self.truth = (TruthModel(mission, truth_tables or _truth_tables(mission), self.streams)
                      if self.spec.model == "truth" else None)
        self.hidden: Uncertainty | TruthModel | None = self.uncertain or self.truth
        self.trajectory: list[TrajectoryPoint] = []
        self.events: list[WorldEvent] = []
        self.robots: dict[str, RobotState] = {
            r.id: RobotState(spec=r, position=(float(r.position[0]), float(r.position[1])),
                             battery=r.battery, alive=not r.failed)
            for r in mission.robots}
        self.obstacles: list[Obstacle] = []
        #: counts the changes of the active obstacles (one appeared or was added)
        self.obstacle_epoch = 0
        self._active_epoch = -1
        self._active_bounds: list[tuple[float, float, float, float, Obstacle]] = []
        self._bucket_epoch = -1
        self._bucket_index: dict[tuple[int, int], tuple[int, ...]] | None = None
        boxes = mission.map.obstacles if mission.map is not None else ()
        for box in boxes:
            self.obstacles.append(Obstacle(
                index=len(self.obstacles), box=box, source="map", active=box.appears_at == 0.0,
                known=box.known and box.appears_at == 0.0))
        self.targets: dict[str, Target] = _place_targets((*mission.tasks,
                                                          *mission.scheduled_tasks))
        self._sensed: set[tuple[str, int]] = set()
        #: per robot, its last scan: (x, y, range, obstacle epoch) and the parts it saw
        self._last_scan: dict[str, tuple[tuple[float, float, float, int], tuple[Box, ...]]] = {}
        #: the sensed parts, by corners (and the signs of their zeros, `_part`)
        self._parts: dict[tuple[Any, ...], Box] = {}
        self._marked: dict[str, set[tuple[Point, Point]]] = {}  # parts on a robot's map
        self._maps: dict[str, Grid] = {}
        #: a simulated team's grid cache (`_route_map`)
        self._grids = grids
        self._travelled: set[str] = set()
        self._map_version: dict[str, int] = {}
        self._hw: dict[str, SimHardware] = {}
        for rid, r in self.robots.items():
            self._log_pose(rid, r.position)
        _faults.schedule(self, mission)
        if self.hidden is not None:
            for rid, r in self.robots.items():
                self._log("hidden_conditions", rid, conditions={
                    s: "good" if self.hidden.is_good(rid, s) else "bad"
                    for s in r.spec.skills})
        if self.uncertain is not None:
            _faults.schedule_random(self, mission)
            for rid in self.robots:
                self._voltage_changed(rid)

    # ------------------------------------------------------------------ queries
    def now(self) -> float:
        return self.clock.now()

    def hardware(self, robot_id: str) -> SimHardware:
        """The robot's sensors and actuators (one object per robot)."""
        if robot_id not in self.robots:
            raise KeyError(robot_id)
        if robot_id not in self._hw:
            self._hw[robot_id] = SimHardware(self, robot_id)
        return self._hw[robot_id]

    def close(self) -> None:
        """Forget the robots' hardware objects once the run ended: each refers back to the
        world (a cycle, which only the cyclic collector would free; `SimRuntime.close`)."""
        self._hw.clear()

    def pose(self, robot_id: str) -> Point:
        return self.robots[robot_id].position

    def alive(self, robot_id: str) -> bool:
        return self.robots[robot_id].alive

    def pose_now(self, robot_id: str) -> Point:
        """Where the robot is at this instant, part-way through its motion tick (what a
        viewer draws; the state itself moves tick by tick)."""
        r = self.robots[robot_id]
        m = r.motion
        if m is None or m.timer is None or m.step_len <= 0.0:
            return r.position
        budget = min(max(0.0, self.clock.now() - m.step_t0) * r.spec.speed, m.step_len)
        return _advance(r.position, m.step[1:], budget)[0][-1]

    def condition_of(self, robot_id: str, skill: str) -> float | None:
        """The true P(K=Good) of a skill, or None while it is nominal (the table's prior holds).

        A failed robot's driving is Table 6.9's 0.001. In the nominal world a skill_degradation
        fault sets its own value and a condition the mission file gave (`skill_condition`) is
        reported as such; in the uncertain world the hidden condition is 1.0 (Good) or 0.0 (Bad).
        """
        r = self.robots[robot_id]
        if skill == DRIVING and not r.alive:
            return FAILED_CONDITION
        if self.hidden is not None:
            return 1.0 if self.hidden.is_good(robot_id, skill) else 0.0
        if skill in r.degraded:
            return r.degraded[skill]
        return r.spec.skill_condition.get(skill)

    def self_test(self, robot_id: str, skill: str) -> float | None:
        """What the robot's self-test of a skill reports (`Hardware.skill_condition`).

        The nominal world's self-test reports the true condition (`condition_of`), as the
        thesis's robots did; the uncertain world's robots have none and must estimate their
        conditions from what they observe (docs/world.md), so it reports nothing, except a
        failed robot's driving (it knows it cannot move).
        """
        if self.hidden is None:
            return self.condition_of(robot_id, skill)
        if skill == DRIVING and not self.robots[robot_id].alive:
            return FAILED_CONDITION
        return None

    def diagnostics(self, robot_id: str) -> dict[str, Any]:
        """The robot's own counters: uses and failed uses per skill, inches driven. A failed
        use is one the device reported (a motor, camera, servo or sensor error).

        The same dict is returned until a counter moves (callers read it, never change it):
        a robot's condition agent polls it several times a second, mostly while nothing
        moved, and tells an unchanged snapshot by identity."""
        r = self.robots[robot_id]
        snapshot = r.counters
        if snapshot is None:
            snapshot = r.counters = {"uses": dict(r.uses), "faults": dict(r.faults),
                                     "odometer": r.odometer}
        return snapshot

    def robot_view(self, robot_id: str) -> Robot:
        """The robot as the task networks should see it now: pose, battery, failure, conditions."""
        r = self.robots[robot_id]
        cond = dict(r.spec.skill_condition)
        cond.update(r.degraded)
        if self.hidden is not None:
            cond = {s: c for s in r.spec.skills
                    if (c := self.condition_of(robot_id, s)) is not None}
        return r.spec.model_copy(update={
            "position": r.position, "battery": max(r.battery, 1e-6),
            "failed": not r.alive, "skill_condition": cond})

    def active_obstacles(self) -> list[Box]:
        return [o.box for o in self.obstacles if o.active]

    def target_positions(self) -> dict[str, Point]:
        """Where every target is now (a carried target is where its carrier is)."""
        return {t.id: (self.robots[t.carried_by].position if t.carried_by else t.position)
                for t in self.targets.values()}

    def target_near(self, p: Point) -> Target | None:
        """The uncarried target within `reach` of `p`, the nearest first."""
        best: Target | None = None
        for t in self.targets.values():
            d = math.dist(t.position, p)
            if t.carried_by is None and d <= self.reach + 1e-9 and (
                    best is None or d < math.dist(best.position, p)):
                best = t
        return best

    def add_targets(self, tasks: Iterable[Task]) -> None:
        """Targets at the points of tasks added at run time (as their `target_present` says),
        where there is none yet."""
        for tid, target in _place_targets(tasks).items():
            if tid not in self.targets and not any(
                    t.position == target.position for t in self.targets.values()):
                self.targets[tid] = target

    def fault_log(self) -> list[WorldEvent]:
        return [e for e in self.events
                if e.kind in ("robot_failure", "skill_degradation", "obstacle_appeared")]

    # ------------------------------------------------------------------ faults
    def fail_robot(self, robot_id: str, reason: str = "fault") -> None:
        """The robot stops for good: its motion and detections end with False."""
        r = self.robots[robot_id]
        if not r.alive:
            return
        r.alive = False
        if r.brownout is not None:
            r.brownout.cancel()
            r.brownout = None
        self._log("robot_failure", robot_id, reason=reason, x=r.position[0], y=r.position[1])
        if r.motion is not None:
            self._finish(robot_id, r.motion, False)
        for d in list(r.detections):
            self._end_detection(robot_id, d, False)

    def degrade_skill(self, robot_id: str, skill: str, condition: float,
                      source: str = "fault") -> None:
        """Nominal world: from now on the skill works on each use with probability `condition`.
        Uncertain world: the skill's hidden condition is Good afterwards with probability
        `condition` (0: Bad), its uses failing as that condition does."""
        if self.uncertain is not None:
            good = self.uncertain.degrade(robot_id, skill, condition)
            self._log("skill_degradation", robot_id, skill=skill, condition=condition,
                      state="good" if good else "bad", source=source)
            return
        self.robots[robot_id].degraded[skill] = condition
        self._log("skill_degradation", robot_id, skill=skill, condition=condition)

    def add_obstacle(self, box: Box, source: str = "fault") -> Obstacle:
        """A new true obstacle, unknown to every robot until sensed."""
        ob = Obstacle(index=len(self.obstacles), box=box, known=False, source=source,
                      active=True)
        self.obstacles.append(ob)
        self.obstacle_epoch += 1
        self._log_obstacle(ob)
        return ob

    def activate(self, ob: Obstacle) -> None:
        """A map obstacle with `appears_at` appears."""
        if not ob.active:
            ob.active = True
            self.obstacle_epoch += 1
            self._log_obstacle(ob)

    def _log_obstacle(self, ob: Obstacle) -> None:
        on = [rid for rid, r in self.robots.items() if contains(ob.box, r.position)]
        self._log("obstacle_appeared", None, obstacle=ob.index, source=ob.source,
                  box=[list(ob.box.min), list(ob.box.max)], on_robots=on)

    # ------------------------------------------------------------------ driving
    def drive(self, robot_id: str, waypoints: Sequence[Point], on_done: Done, *,
              carrying: str | None = None, dst: Point | None = None, replan: bool = False
              ) -> None:
        """`Hardware.drive` for `robot_id`; `carrying`/`dst`/`replan` are move_target's."""
        r = self.robots[robot_id]
        if r.motion is not None:
            self._finish(robot_id, r.motion, False)   # a new command preempts the old one
        m = _Motion(waypoints=self._steps(r.position, waypoints), on_done=on_done,
                    carrying=carrying, dst=dst, replan=replan)
        m.fail_at = self._truth_fail_at(robot_id, r.position, m.waypoints)
        r.motion = m
        if not r.alive:
            self._finish(robot_id, m, False, refused="robot failed")
        elif DRIVING not in r.spec.skills:
            self._finish(robot_id, m, False, refused="no driving skill")
        elif not self._works(robot_id, DRIVING):
            self._finish(robot_id, m, False)
        elif m.active:
            self._plan_step(robot_id, m)

    def _steps(self, start: Point, waypoints: Sequence[Point]) -> list[Point]:
        """The waypoints with long legs cut into steps of at most one grid cell."""
        cell = self.mission.map.resolution if self.mission.map is not None else 1.0
        out: list[Point] = []
        cur = start
        for p in waypoints:
            q = (float(p[0]), float(p[1]))
            n = max(1, math.ceil(math.dist(cur, q) / cell - 1e-9))
            out.extend((cur[0] + (q[0] - cur[0]) * k / n, cur[1] + (q[1] - cur[1]) * k / n)
                       for k in range(1, n))
            out.append(q)
            cur = q
        return out

    def stop(self, robot_id: str) -> None:
        r = self.robots[robot_id]
        if r.motion is not None:
            self._finish(robot_id, r.motion, False)

    def _blocking(self, a: Point, b: Point) -> Obstacle | None:
        """The first active obstacle the segment a-b enters (one the robot is already inside
        of, because it appeared on top of it, does not hold the robot)."""
        # `segment_hits_box`'s own first test, made once for the segment: a box clear of the
        # segment's bounding box (by the same slack) cannot be hit, so it is skipped before
        # the two calls (a tick checks one short step against every obstacle of the map)
        ax, ay = a
        bx, by = b
        slack = 1e-6 * (1.0 + abs(bx - ax) + abs(by - ay))
        active = self._active()
        index = (self._bucket_index if self._bucket_epoch == self._active_epoch
                 else self._buckets())
        # both ends in one bucket (the bounding box's corners are the ends' coordinates)
        i0, j0 = math.floor(ax / BUCKET), math.floor(ay / BUCKET)
        near: Sequence[int] | None = None
        if (index is not None and slack < 0.5 * BUCKET and i0 == math.floor(bx / BUCKET)
                and j0 == math.floor(by / BUCKET)):
            near = index.get((i0, j0), ())     # the common case: within one bucket
            if not near:
                return None                     # (mostly with no obstacle near it)
        lo_x, hi_x = (ax, bx) if ax <= bx else (bx, ax)
        lo_y, hi_y = (ay, by) if ay <= by else (by, ay)
        if near is None:
            near = self._near(lo_x, lo_y, hi_x, hi_y, slack)
        for k in near:
            x0, y0, x1, y1, ob = active[k]
            if hi_x < x0 - slack or lo_x > x1 + slack or hi_y < y0 - slack or lo_y > y1 + slack:
                continue
            box = ob.box
            if not contains(box, a) and segment_hits_box(a, b, box):
                return ob
        return None

    def _near(self, lo_x: float, lo_y: float, hi_x: float, hi_y: float, slack: float
              ) -> Sequence[int]:
        """The positions in `_active()`, in order, of every obstacle that may lie within
        `slack` of the rectangle (lo_x, lo_y)-(hi_x, hi_y): those of the buckets it covers
        (`_bucket_index`), or all of them when the index cannot say."""
        index = self._buckets()
        if index is None or slack >= 0.5 * BUCKET:
            return range(len(self._active_bounds))
        i0, i1 = math.floor(lo_x / BUCKET), math.floor(hi_x / BUCKET)
        j0, j1 = math.floor(lo_y / BUCKET), math.floor(hi_y / BUCKET)
        if i0 == i1 and j0 == j1:
            return index.get((i0, j0), ())
        if (i1 - i0 + 1) * (j1 - j0 + 1) > MAX_LOOKUP:
            return range(len(self._active_bounds))
        return sorted({k for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)
                       for k in index.get((i, j), ())})

    def _buckets(self) -> dict[tuple[int, int], tuple[int, ...]] | None:
        """The active obstacles by square bucket of `BUCKET` inches: a bucket lists (in
        order) every obstacle whose box, grown by one bucket on each side, meets it, so a
        segment shorter than half a bucket finds every box it could touch in the buckets of
        its own bounding box. None when an obstacle would cover too many buckets (the index
        would cost more than the loop it saves). Made again only when an obstacle appeared."""
        active = self._active()
        if self._bucket_epoch != self._active_epoch:
            self._bucket_epoch = self._active_epoch
            index: dict[tuple[int, int], list[int]] | None = {}
            for k, (x0, y0, x1, y1, _) in enumerate(active):
                i0, i1 = math.floor(x0 / BUCKET) - 1, math.floor(x1 / BUCKET) + 1
                j0, j1 = math.floor(y0 / BUCKET) - 1, math.floor(y1 / BUCKET) + 1
                if index is None or (i1 - i0 + 1) * (j1 - j0 + 1) > MAX_BUCKETS:
                    index = None
                    break
                for i in range(i0, i1 + 1):
                    for j in range(j0, j1 + 1):
                        index.setdefault((i, j), []).append(k)
            self._bucket_index = (None if index is None
                                  else {c: tuple(ks) for c, ks in index.items()})
        return self._bucket_index

    def _active(self) -> list[tuple[float, float, float, float, Obstacle]]:
        """The active obstacles in order, with their bounds as plain numbers, made again only
        when one appeared (every tick's step and every scan loops over them)."""
        if self._active_epoch != self.obstacle_epoch:
            self._active_bounds = [(ob.box.min[0], ob.box.min[1], ob.box.max[0],
                                    ob.box.max[1], ob) for ob in self.obstacles if ob.active]
            self._active_epoch = self.obstacle_epoch
        return self._active_bounds

    def _plan_step(self, robot_id: str, m: _Motion) -> None:
        """Schedule the next tick. Every step (waypoint to waypoint, at most one grid cell) the
        tick sets off on is checked whole first: a robot never starts a step into an obstacle,
        so it stops on a waypoint (a free lattice point of a planned path), not inside a cell
        the planner has blocked."""
        r = self.robots[robot_id]
        budget = r.spec.speed * self.spec.tick
        if m.fail_at is not None and m.waypoints:        # truth world: travel failure ahead
            if m.fail_at - m.driven <= 1e-9:
                self.fail_robot(robot_id, reason="truth:travel")
                return
            budget = min(budget, m.fail_at - m.driven)
        if self.uncertain is not None and m.waypoints:   # end the step where it would stall
            to_stall = self.uncertain.inches_to_stall(robot_id)
            if to_stall <= 1e-9:
                self.fail_robot(robot_id, reason="stall")
                return
            budget = min(budget, to_stall)
        pts, rest, length = _advance(r.position, m.waypoints, budget)
        if length <= 1e-12:
            self._arrive(robot_id, m)
            return
        passed = len(m.waypoints) - len(rest)
        mid_step = bool(rest) and pts[-1] != rest[0] and (
            passed == 0 or pts[-1] != m.waypoints[passed - 1])
        ahead = [r.position, *m.waypoints[:passed + (1 if mid_step else 0)]]
        clear: set[tuple[Point, Point]] = set()
        m.clear = (self.obstacle_epoch, clear)
        for i, (a, b) in enumerate(itertools.pairwise(ahead)):
            ob = self._blocking(a, b)
            if ob is None:
                clear.add((a, b))
                continue
            if i == 0:      # the step under way: something appeared in front of the robot
                self._log("blocked", robot_id, obstacle=ob.index, x=a[0], y=a[1])
                self._finish(robot_id, m, False)
                return
            pts, rest = ahead[:i + 1], m.waypoints[i:]     # up to that step's start only
            length = sum(math.dist(p, q) for p, q in itertools.pairwise(pts))
            m.blocked_by = ob
            break
        m.step, m.rest, m.step_len, m.step_t0 = pts, rest, length, self.clock.now()
        m.timer = self.clock.call_later(length / r.spec.speed,
                                        lambda: self._apply_step(robot_id, m))

    def _apply_step(self, robot_id: str, m: _Motion) -> None:
        if not m.active:
            return
        m.timer = None
        r = self.robots[robot_id]
        epoch, clear = m.clear
        if epoch != self.obstacle_epoch:
            clear = set()
        for a, b in itertools.pairwise(m.step):   # it may have appeared during the tick
            if (a, b) in clear:     # as planned, and nothing appeared since: still clear
                continue
            ob = self._blocking(a, b)
            if ob is not None:
                self._log("blocked", robot_id, obstacle=ob.index, x=r.position[0],
                          y=r.position[1])
                self._finish(robot_id, m, False)
                return
        self._moved(robot_id, m.step[-1], m.step_len, carrying=m.carrying is not None)
        m.waypoints = m.rest
        m.driven += m.step_len
        if self.uncertain is not None:
            if self.uncertain.drove(robot_id, m.step_len):
                self.fail_robot(robot_id, reason="stall")
                return
            if not self._voltage_changed(robot_id):
                return
        elif r.battery < MIN_VOLTAGE:
            self.fail_robot(robot_id, reason="battery")
            return
        if m.blocked_by is not None:
            self._log("blocked", robot_id, obstacle=m.blocked_by.index, x=r.position[0],
                      y=r.position[1])
            self._finish(robot_id, m, False)
            return
        if not m.waypoints:
            self._arrive(robot_id, m)
            return
        if m.replan and not self._replan(robot_id, m):
            return
        self._plan_step(robot_id, m)

    def _arrive(self, robot_id: str, m: _Motion) -> None:
        """The motion reached its last waypoint. In the truth world an attempt drawn to fail
        once there (F = Yes, H = No) fails the robot on arrival at its task's point."""
        draw = self.truth.pending.get(robot_id) if self.truth is not None else None
        r = self.robots[robot_id]
        if (self.truth is not None and draw is not None and draw.cause in ("skill", "task")
                and m.carrying is None
                and math.dist(r.position, self.truth.targets[draw.task]) <= self.reach + 1e-9):
            self.fail_robot(robot_id, reason=f"truth:{draw.cause}")
            return
        self._finish(robot_id, m, True)

    def _truth_fail_at(self, robot_id: str, start: Point, steps: Sequence[Point]
                       ) -> float | None:
        """Truth world: where along a drive its attempt's travel failure happens (F = No: a
        drawn fraction of the attempt's first drive), else None."""
        draw = self.truth.pending.get(robot_id) if self.truth is not None else None
        if draw is None or draw.cause != "travel" or robot_id in self._travelled:
            return None
        self._travelled.add(robot_id)
        length = sum(math.dist(a, b) for a, b in itertools.pairwise([start, *steps]))
        return draw.fraction * length

    def task_started(self, robot_id: str, task: str, evidence: Mapping[str, Any]) -> None:
        """`Hardware.task_started`: the robot sets off on `task` with this record evidence.
        The truth world draws the attempt's outcome (logged as truth_outcome); the others
        only note it."""
        if self.truth is None or robot_id not in self.robots or task not in self.truth.skills:
            return
        draw = self.truth.begin(robot_id, task, evidence, self.robots[robot_id].battery)
        self._travelled.discard(robot_id)
        self._log("truth_outcome", robot_id, task=task, f=draw.f, g=draw.g, h=draw.h,
                  cause=draw.cause)

    def _moved(self, robot_id: str, p: Point, length: float, carrying: bool = False) -> None:
        r = self.robots[robot_id]
        r.position = p
        r.odometer += length
        r.counters = None
        r.battery -= r.spec.battery_drain * length
        if carrying and self.uncertain is not None:     # the arm works while it carries
            r.battery -= self.spec.battery.work_drain * length / r.spec.speed
        self._log_pose(robot_id, p)

    def _settle(self, robot_id: str, m: _Motion) -> None:
        """A motion ended mid-step (stop, preemption, failure): the robot is where it got to."""
        r = self.robots[robot_id]
        elapsed = self.clock.now() - m.step_t0
        if m.timer is None or elapsed <= 0.0 or m.step_len <= 0.0:
            return
        pts, _, length = _advance(r.position, m.step[1:],
                                  min(elapsed * r.spec.speed, m.step_len))
        self._moved(robot_id, pts[-1], length, carrying=m.carrying is not None)
        if self.uncertain is not None:     # what the part step cost shows at once, not inside
            stalled = self.uncertain.drove(robot_id, length)
            self.clock.call_later(0.0, lambda: self._after_part_step(robot_id, stalled))

    def _after_part_step(self, robot_id: str, stalled: bool) -> None:
        if stalled:
            self.fail_robot(robot_id, reason="stall")
        else:
            self._voltage_changed(robot_id)

    def _replan(self, robot_id: str, m: _Motion) -> bool:
        """Carrying on the robot's own map: scan, and re-route when the map has changed."""
        r = self.robots[robot_id]
        before = self._map_version.get(robot_id, 0)
        self.scan(robot_id)
        if self._map_version.get(robot_id, 0) == before or m.dst is None:
            return True
        try:
            m.waypoints = self._steps(r.position, self._route_map(robot_id).path(r.position,
                                                                              m.dst))
        except PlanningError:
            self._finish(robot_id, m, False)
            return False
        return True

    def _finish(self, robot_id: str, m: _Motion, ok: bool, refused: str | None = None) -> None:
        if not m.active:
            return
        m.active = False
        if m.timer is not None:
            m.timer.cancel()
            self._settle(robot_id, m)
        r = self.robots[robot_id]
        if r.motion is m:
            r.motion = None
        if refused:
            self._log("refused", robot_id, call="drive", reason=refused)
        if m.carrying is not None:
            t = self.targets[m.carrying]
            t.carried_by = None
            if ok and m.dst is not None:
                t.position = m.dst
                self._log("target_moved", robot_id, target=t.id, x=t.position[0],
                          y=t.position[1])
            else:
                t.position = r.position
                self._log("target_dropped", robot_id, target=t.id, x=t.position[0],
                          y=t.position[1])
        self._later(m.on_done, ok)

    # ------------------------------------------------------------------ sensing
    def scan(self, robot_id: str) -> list[Box]:
        """What the robot's IR range sensor sees now (see `geometry.sensed_part`).

        Every scan is one use of the sensor (its draw comes first, as ever). A scan from the
        pose of the robot's last one, with the same range and no obstacle appeared since, sees
        what that one saw: its parts are returned again, and what it logged and mapped stays
        done (a sensed part is logged once, and marking a part again blocks nothing new)."""
        r = self.robots[robot_id]
        if not r.alive or not self._works(robot_id, SENSOR):
            return []
        (x, y), reach = r.position, r.spec.sensor_range
        key = (x, y, reach, self.obstacle_epoch)
        last = self._last_scan.get(robot_id)
        if last is not None and last[0] == key:
            return list(last[1])
        out: list[Box] = []
        # parts of obstacles not on the start map: only they can change the robot's own map
        # (a part of a known box blocks lattice points its whole box blocked from the start)
        unknown: list[Box] = []
        for x0, y0, x1, y1, ob in self._active():
            # farther than reach along one axis: out of range (`sensed_part`)
            if x0 - x > reach or x - x1 > reach or y0 - y > reach or y - y1 > reach:
                continue
            bounds = sensed_bounds(x, y, reach, x0, y0, x1, y1)
            if bounds is None:
                continue
            part = self._part(bounds)
            out.append(part)
            if ob.known:
                continue
            unknown.append(part)
            if (robot_id, ob.index) not in self._sensed:
                self._sensed.add((robot_id, ob.index))
                self._log("obstacle_sensed", robot_id, obstacle=ob.index,
                          part=[list(part.min), list(part.max)])
        self._hw_map_update(robot_id, unknown)
        self._last_scan[robot_id] = (key, tuple(out))
        return out

    def _part(self, bounds: tuple[Point, Point]) -> Box:
        """The sensed part with these corners: one `Box` per distinct part of a run (a Box is
        immutable; a robot that sees a whole box, or the same end of a wall, sees it again).
        0.0 and -0.0 are one key but print apart, so corners with a zero are kept by their
        signs too."""
        (a, b), (c, d) = bounds
        key: tuple[Any, ...] = bounds
        if a == 0.0 or b == 0.0 or c == 0.0 or d == 0.0:
            key = (a, b, c, d, math.copysign(1.0, a), math.copysign(1.0, b),
                   math.copysign(1.0, c), math.copysign(1.0, d))
        part = self._parts.get(key)
        if part is None:
            part = self._parts[key] = sensed_box(bounds[0], bounds[1])
        return part

    def _robot_map(self, robot_id: str) -> Grid:
        """The robot's own map: the planners' initial one (built as they build it) plus
        everything the robot has sensed."""
        if robot_id not in self._maps:
            self._maps[robot_id] = mission_grid(self.mission)
        return self._maps[robot_id]

    def _route_map(self, robot_id: str) -> Grid:
        """The grid a robot's body routes on: its own map, or the grid of the team's cache
        that blocks the same lattice points (the same spec, so the same paths to the last
        bit), whose distance fields the robot's agents may have searched already."""
        own = self._robot_map(robot_id)
        shared = self._grids.same_cells(own) if self._grids is not None else None
        return shared if shared is not None else own

    def _hw_map_update(self, robot_id: str, boxes: list[Box]) -> None:
        """Mark sensed parts on the robot's map. A part marked before is left out: its lattice
        points are blocked still (a map's blocked points only grow), so it would change
        nothing."""
        marked = self._marked.setdefault(robot_id, set())
        new = [b for b in boxes if (b.min, b.max) not in marked]
        if not new:
            return
        if self._robot_map(robot_id).add_obstacles(new):
            self._map_version[robot_id] = self._map_version.get(robot_id, 0) + 1
        marked.update((b.min, b.max) for b in new)

    def detect(self, robot_id: str, point: Point, on_done: Done) -> None:
        """`Hardware.detect_target`: the robot looks for `detect_time` seconds.

        Nominal world: the answer comes `detect_time` seconds later. Uncertain world: the look
        is one use of the camera (a failed use ends it at once, no picture); a present target
        within reach is spotted after the look time drawn for the camera's condition, and the
        answer comes then, or after `detect_time` when nothing was spotted."""
        r = self.robots[robot_id]
        d = _Detection(point=(float(point[0]), float(point[1])), on_done=on_done,
                       started=self.clock.now())
        if not r.alive or CAMERA not in r.spec.skills:
            self._log("refused", robot_id, call="detect_target",
                      reason="robot failed" if not r.alive else "no camera skill")
            self._later(on_done, False)
            return
        r.detections.append(d)
        delay = self.spec.detect_time
        if self.uncertain is not None:
            d.spotted_after = self.uncertain.look_time(robot_id)
            d.malfunction = not self._works(robot_id, CAMERA)
            visible = (self.target_near(d.point) is not None
                       and math.dist(r.position, d.point) <= self.reach + 1e-9)
            if d.malfunction:
                delay = 0.0
            elif visible and d.spotted_after <= delay:
                delay = d.spotted_after
        d.timer = self.clock.call_later(delay, lambda: self._end_detection(robot_id, d, None))

    def _end_detection(self, robot_id: str, d: _Detection, forced: bool | None) -> None:
        if not d.active:
            return
        d.active = False
        r = self.robots[robot_id]
        r.detections.remove(d)
        looked = self.clock.now() - d.started
        if self.uncertain is not None and looked > 0.0:     # looking is work
            r.battery -= self.spec.battery.work_drain * looked
            self._check_voltage_soon(robot_id)
        if forced is not None:
            if d.timer is not None:
                d.timer.cancel()
            self._later(d.on_done, forced)
            return
        target = self.target_near(d.point)
        found, why = False, "absent"
        if self.uncertain is not None and d.malfunction:
            why = "camera malfunction"
        elif math.dist(r.position, d.point) > self.reach + 1e-9:
            why = "out of reach"
        elif target is not None:
            if self.uncertain is not None:
                spotted = d.spotted_after is not None and d.spotted_after <= looked + 1e-9
                found, why = spotted, "found" if spotted else "missed"
            elif not self._works(robot_id, CAMERA):
                why = "camera malfunction"
            elif self.rng.random() < self.spec.detect_probability:
                found = True
            else:
                why = "missed"
        extra = {"looked": looked} if self.uncertain is not None else {}
        if found and target is not None:
            self._log("target_found", robot_id, target=target.id, x=d.point[0], y=d.point[1],
                      **extra)
        else:
            self._log("target_not_found", robot_id, x=d.point[0], y=d.point[1], reason=why,
                      **extra)
        self._later(d.on_done, found)

    # ------------------------------------------------------------------ the arm
    def move_target(self, robot_id: str, src: Point, dst: Point, on_done: Done,
                    waypoints: Sequence[Point] | None = None) -> None:
        """`Hardware.move_target` (see `SimHardware.move_target`)."""
        r = self.robots[robot_id]
        target = self.target_near(src)
        reason = ("robot failed" if not r.alive else "no arm skill" if ARM not in r.spec.skills
                  else "not at src" if math.dist(r.position, src) > self.reach + 1e-9
                  else "no target at src" if target is None else None)
        if reason is not None or target is None:
            self._log("refused", robot_id, call="move_target", reason=reason)
            self._later(on_done, False)
            return
        if not self._works(robot_id, ARM):
            self._later(on_done, False)
            return
        dst = (float(dst[0]), float(dst[1]))
        if waypoints is None:
            try:
                self.scan(robot_id)
                path = self._route_map(robot_id).path(r.position, dst)
            except PlanningError as e:
                self._log("refused", robot_id, call="move_target", reason=str(e))
                self._later(on_done, False)
                return
        else:
            path = list(waypoints)
        target.carried_by = robot_id
        self._log("target_picked", robot_id, target=target.id, x=target.position[0],
                  y=target.position[1])
        self.drive(robot_id, path, on_done, carrying=target.id, dst=dst,
                   replan=waypoints is None)

    # ------------------------------------------------------------------ helpers
    def _works(self, robot_id: str, skill: str) -> bool:
        """One use of a skill: whether it works. Nominal world: a degraded skill works with
        probability equal to its condition, others always. Uncertain world: it fails with the
        probability of its hidden condition, and takes its volts."""
        r = self.robots[robot_id]
        r.uses[skill] = r.uses.get(skill, 0) + 1
        r.counters = None       # (this use's counts, a failed one's too: a new snapshot)
        if self.uncertain is not None:
            ok = self.uncertain.use(robot_id, skill)
            drain = self.uncertain.use_drain(skill)
            if drain > 0.0:
                r.battery -= drain
                self._check_voltage_soon(robot_id)
        else:
            c = r.degraded.get(skill)
            ok = c is None or self.rng.random() < c
        if ok:
            return True
        r.faults[skill] = r.faults.get(skill, 0) + 1
        if self.uncertain is not None:
            self._log("skill_malfunction", robot_id, skill=skill, use=r.uses[skill])
        else:
            self._log("skill_malfunction", robot_id, skill=skill)
        return False

    def _check_voltage_soon(self, robot_id: str) -> None:
        """`_voltage_changed` at once but not inside the call under way (a use, a look)."""
        def check() -> None:
            self._voltage_changed(robot_id)
        self.clock.call_later(0.0, check)

    def _voltage_changed(self, robot_id: str) -> bool:
        """Uncertain world, after the robot's battery changed: at the minimum voltage it fails;
        below the brown-out level its brown-out clock runs at the new rate. True while alive."""
        r = self.robots[robot_id]
        if self.uncertain is None or not r.alive:
            return r.alive
        if r.brownout is not None:
            r.brownout.cancel()
            r.brownout = None
        if r.battery <= self.spec.battery.min_voltage:
            self.fail_robot(robot_id, reason="battery")
            return False
        delay = self.uncertain.voltage_changed(robot_id, r.battery, self.clock.now())
        if delay <= 0.0:
            self.fail_robot(robot_id, reason="brownout")
            return False
        if math.isfinite(delay):
            r.brownout = self.clock.call_later(delay, lambda: self._brownout(robot_id))
        return True

    def _brownout(self, robot_id: str) -> None:
        self.robots[robot_id].brownout = None
        self.fail_robot(robot_id, reason="brownout")

    def _later(self, on_done: Done, value: bool) -> None:
        self.clock.call_later(0.0, lambda: on_done(value))

    def _log(self, kind: str, robot: str | None, **data: Any) -> None:
        self.events.append(WorldEvent(self.clock.now(), kind, robot, data))

    def _log_pose(self, robot_id: str, p: Point) -> None:
        self.trajectory.append(TrajectoryPoint(self.clock.now(), robot_id, p[0], p[1]))


class SimHardware:
    """One simulated robot's `Hardware`; all calls go to the shared `World`."""

    def __init__(self, world: World, robot_id: str) -> None:
        self.world = world
        self.robot_id = robot_id

    def pose(self) -> Point:
        return self.world.robots[self.robot_id].position

    def battery(self) -> float:
        return self.world.robots[self.robot_id].battery

    def alive(self) -> bool:
        return self.world.robots[self.robot_id].alive

    def drive(self, waypoints: Sequence[Point], on_done: Callable[[bool], None]) -> None:
        self.world.drive(self.robot_id, waypoints, on_done)

    def stop(self) -> None:
        self.world.stop(self.robot_id)

    def range_scan(self) -> list[Box]:
        return self.world.scan(self.robot_id)

    def detect_target(self, point: Point, on_done: Callable[[bool], None]) -> None:
        self.world.detect(self.robot_id, point, on_done)

    def move_target(self, src: Point, dst: Point, on_done: Callable[[bool], None],
                    waypoints: Sequence[Point] | None = None) -> None:
        """Carry the target at `src` to `dst`. With `waypoints` the robot follows them (as
        `drive`); without, it plans on its own map (known obstacles and what it has sensed),
        scanning every tick and re-routing around what it finds."""
        self.world.move_target(self.robot_id, src, dst, on_done, waypoints)

    def skill_condition(self, skill: str) -> float | None:
        """The robot's self-test of a skill (`World.self_test`): None while nominal, and in the
        uncertain world, where robots have no self-test."""
        return self.world.self_test(self.robot_id, skill)

    def diagnostics(self) -> dict[str, Any]:
        """The robot's device counters (`World.diagnostics`): uses, failed uses, odometer."""
        return self.world.diagnostics(self.robot_id)

    def carrying(self) -> str | None:
        m = self.world.robots[self.robot_id].motion
        return m.carrying if m is not None else None

    def task_started(self, task: str, evidence: Mapping[str, Any]) -> None:
        """The robot declares the task it sets off on (`World.task_started`)."""
        self.world.task_started(self.robot_id, task, evidence)


def _truth_tables(mission: Mission) -> TableSet:
    """The truth world's generative tables (`world.truth_cpts`), which must be normalised."""
    ref = mission.world.truth_cpts or ""
    try:
        tables = load_tables(ref, base_dir=mission.extra.get("base_dir"))
    except InputError as e:
        raise InputError(e.source, "world.truth_cpts", e.message) from None
    if not tables.normalised:
        raise InputError(ref, "world.truth_cpts", "the truth tables must be normalised (a "
                                                   "generative model's rows are distributions)")
    return tables


def _place_targets(tasks: Iterable[Task]) -> dict[str, Target]:
    """One target at each distinct task point, unless a task there says `target_present: false`.

    A delivery task (Tasks 2/4/6) shares its point with the detection task before it, so the
    point's target exists only when every task at that point agrees it is present.
    """
    groups: dict[Point, list[bool]] = {}
    names: dict[Point, str] = {}
    for t in tasks:
        p = (float(t.target[0]), float(t.target[1]))
        groups.setdefault(p, []).append(t.target_present)
        names.setdefault(p, t.id)
    return {names[p]: Target(id=names[p], position=p)
            for p, flags in groups.items() if all(flags)}
