"""The simulated world: the true state the robots act in, and a `Hardware` for every robot.

Agents never read this state directly. They act and sense only through `World.hardware(robot)`
(the `bnmrta.world.hardware.Hardware` protocol), so what a robot knows of the map, of targets and
of its own faults is what its sensors told it. The world is the ground truth a report compares
against: true poses and batteries, alive flags, skill conditions, every obstacle (the known ones,
the `known: false` ones robots have to sense, and those that appear later), and the targets.

Time is the runtime's: motion advances in ticks of `mission.world.tick` seconds scheduled with
`call_later`, so a discrete-event runtime runs it as fast as the CPU allows and a wall-clock one
in real time. Every random draw (detection, degraded skills) comes from one seeded generator in
event order, so a run is a function of the mission and its seed. Callbacks are never called from
inside the call that was given them: they are always scheduled (at delay 0 when immediate).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bnmrta.core.domain import Box, Mission, Point, Robot, Task
from bnmrta.runtime.base import Clock, TimerHandle
from bnmrta.world import faults as _faults
from bnmrta.world.geometry import contains, segment_hits_box, sensed_part
from bnmrta.world.grid import Grid, PlanningError, mission_grid

#: Table 6.9: P(K=Good | J) of a failed robot's driving (docs/reproducing.md §2.6).
FAILED_CONDITION = 0.001
#: Table 6.5: the minimum working voltage; a robot whose battery falls below it fails.
MIN_VOLTAGE = 2.0
#: The skill each hardware call uses (the thesis's skill names, Sec. 9.2.1).
DRIVING, CAMERA, ARM, SENSOR = "driving", "camera", "arm", "sensor"

Done = Callable[[bool], None]


@dataclass(frozen=True)
class TrajectoryPoint:
    """One sample of a robot's true pose: at the start and after every motion tick."""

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


@dataclass
class _Detection:
    point: Point
    on_done: Done
    timer: TimerHandle | None = None
    active: bool = True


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

    `runtime` needs only `now()` and `call_later()`; `rng` defaults to one seeded with
    `mission.seed`. `reach` (inches) is how close a robot must be to a point to see or grab the
    target there, and how close a target must be to the point looked at.
    """

    def __init__(self, mission: Mission, runtime: Clock,
                 rng: np.random.Generator | int | None = None, *, reach: float = 3.0) -> None:
        self.mission = mission
        self.clock = runtime
        self.rng = (rng if isinstance(rng, np.random.Generator)
                    else np.random.default_rng(mission.seed if rng is None else rng))
        self.reach = reach
        self.spec = mission.world
        self.trajectory: list[TrajectoryPoint] = []
        self.events: list[WorldEvent] = []
        self.robots: dict[str, RobotState] = {
            r.id: RobotState(spec=r, position=(float(r.position[0]), float(r.position[1])),
                             battery=r.battery, alive=not r.failed)
            for r in mission.robots}
        self.obstacles: list[Obstacle] = []
        boxes = mission.map.obstacles if mission.map is not None else ()
        for box in boxes:
            self.obstacles.append(Obstacle(
                index=len(self.obstacles), box=box, source="map", active=box.appears_at == 0.0,
                known=box.known and box.appears_at == 0.0))
        self.targets: dict[str, Target] = _place_targets((*mission.tasks,
                                                          *mission.scheduled_tasks))
        self._sensed: set[tuple[str, int]] = set()
        self._maps: dict[str, Grid] = {}
        self._map_version: dict[str, int] = {}
        self._hw: dict[str, SimHardware] = {}
        for rid, r in self.robots.items():
            self._log_pose(rid, r.position)
        _faults.schedule(self, mission)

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

        A failed robot's driving is Table 6.9's 0.001; a skill_degradation fault sets its own
        value; a condition the mission file gave (`skill_condition`) is reported as such.
        """
        r = self.robots[robot_id]
        if skill == DRIVING and not r.alive:
            return FAILED_CONDITION
        if skill in r.degraded:
            return r.degraded[skill]
        return r.spec.skill_condition.get(skill)

    def robot_view(self, robot_id: str) -> Robot:
        """The robot as the task networks should see it now: pose, battery, failure, conditions."""
        r = self.robots[robot_id]
        cond = dict(r.spec.skill_condition)
        cond.update(r.degraded)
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
        self._log("robot_failure", robot_id, reason=reason, x=r.position[0], y=r.position[1])
        if r.motion is not None:
            self._finish(robot_id, r.motion, False)
        for d in list(r.detections):
            self._end_detection(robot_id, d, False)

    def degrade_skill(self, robot_id: str, skill: str, condition: float) -> None:
        """From now on the skill works on each use with probability `condition`."""
        self.robots[robot_id].degraded[skill] = condition
        self._log("skill_degradation", robot_id, skill=skill, condition=condition)

    def add_obstacle(self, box: Box, source: str = "fault") -> Obstacle:
        """A new true obstacle, unknown to every robot until sensed."""
        ob = Obstacle(index=len(self.obstacles), box=box, known=False, source=source,
                      active=True)
        self.obstacles.append(ob)
        self._log_obstacle(ob)
        return ob

    def activate(self, ob: Obstacle) -> None:
        """A map obstacle with `appears_at` appears."""
        if not ob.active:
            ob.active = True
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
        r.motion = m
        if not r.alive:
            self._finish(robot_id, m, False, refused="robot failed")
        elif DRIVING not in r.spec.skills:
            self._finish(robot_id, m, False, refused="no driving skill")
        elif not self._works(robot_id, DRIVING):
            self._finish(robot_id, m, False)
        else:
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
        for ob in self.obstacles:
            if ob.active and not contains(ob.box, a) and segment_hits_box(a, b, ob.box):
                return ob
        return None

    def _plan_step(self, robot_id: str, m: _Motion) -> None:
        """Schedule the next tick. Every step (waypoint to waypoint, at most one grid cell) the
        tick sets off on is checked whole first: a robot never starts a step into an obstacle,
        so it stops on a waypoint (a free lattice point of a planned path), not inside a cell
        the planner has blocked."""
        r = self.robots[robot_id]
        pts, rest, length = _advance(r.position, m.waypoints, r.spec.speed * self.spec.tick)
        if length <= 1e-12:
            self._finish(robot_id, m, True)
            return
        passed = len(m.waypoints) - len(rest)
        mid_step = bool(rest) and pts[-1] != rest[0] and (
            passed == 0 or pts[-1] != m.waypoints[passed - 1])
        ahead = [r.position, *m.waypoints[:passed + (1 if mid_step else 0)]]
        for i, (a, b) in enumerate(itertools.pairwise(ahead)):
            ob = self._blocking(a, b)
            if ob is None:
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
        for a, b in itertools.pairwise(m.step):   # it may have appeared during the tick
            ob = self._blocking(a, b)
            if ob is not None:
                self._log("blocked", robot_id, obstacle=ob.index, x=r.position[0],
                          y=r.position[1])
                self._finish(robot_id, m, False)
                return
        self._moved(robot_id, m.step[-1], m.step_len)
        m.waypoints = m.rest
        if r.battery < MIN_VOLTAGE:
            self.fail_robot(robot_id, reason="battery")
            return
        if m.blocked_by is not None:
            self._log("blocked", robot_id, obstacle=m.blocked_by.index, x=r.position[0],
                      y=r.position[1])
            self._finish(robot_id, m, False)
            return
        if not m.waypoints:
            self._finish(robot_id, m, True)
            return
        if m.replan and not self._replan(robot_id, m):
            return
        self._plan_step(robot_id, m)

    def _moved(self, robot_id: str, p: Point, length: float) -> None:
        r = self.robots[robot_id]
        r.position = p
        r.odometer += length
        r.battery -= r.spec.battery_drain * length
        self._log_pose(robot_id, p)

    def _settle(self, robot_id: str, m: _Motion) -> None:
        """A motion ended mid-step (stop, preemption, failure): the robot is where it got to."""
        r = self.robots[robot_id]
        elapsed = self.clock.now() - m.step_t0
        if m.timer is None or elapsed <= 0.0 or m.step_len <= 0.0:
            return
        pts, _, length = _advance(r.position, m.step[1:],
                                  min(elapsed * r.spec.speed, m.step_len))
        self._moved(robot_id, pts[-1], length)

    def _replan(self, robot_id: str, m: _Motion) -> bool:
        """Carrying on the robot's own map: scan, and re-route when the map has changed."""
        r = self.robots[robot_id]
        before = self._map_version.get(robot_id, 0)
        self.scan(robot_id)
        if self._map_version.get(robot_id, 0) == before or m.dst is None:
            return True
        try:
            m.waypoints = self._steps(r.position, self._robot_map(robot_id).path(r.position,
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
        """What the robot's IR range sensor sees now (see `geometry.sensed_part`)."""
        r = self.robots[robot_id]
        if not r.alive or not self._works(robot_id, SENSOR):
            return []
        out: list[Box] = []
        for ob in self.obstacles:
            if not ob.active:
                continue
            part = sensed_part(r.position, ob.box, r.spec.sensor_range)
            if part is None:
                continue
            out.append(part)
            if not ob.known and (robot_id, ob.index) not in self._sensed:
                self._sensed.add((robot_id, ob.index))
                self._log("obstacle_sensed", robot_id, obstacle=ob.index,
                          part=[list(part.min), list(part.max)])
        self._hw_map_update(robot_id, out)
        return out

    def _robot_map(self, robot_id: str) -> Grid:
        """The robot's own map: the planners' initial one (built as they build it) plus
        everything the robot has sensed."""
        if robot_id not in self._maps:
            self._maps[robot_id] = mission_grid(self.mission)
        return self._maps[robot_id]

    def _hw_map_update(self, robot_id: str, boxes: list[Box]) -> None:
        if boxes and self._robot_map(robot_id).add_obstacles(boxes):
            self._map_version[robot_id] = self._map_version.get(robot_id, 0) + 1

    def detect(self, robot_id: str, point: Point, on_done: Done) -> None:
        """`Hardware.detect_target`: the answer comes `detect_time` seconds later."""
        r = self.robots[robot_id]
        d = _Detection(point=(float(point[0]), float(point[1])), on_done=on_done)
        if not r.alive or CAMERA not in r.spec.skills:
            self._log("refused", robot_id, call="detect_target",
                      reason="robot failed" if not r.alive else "no camera skill")
            self._later(on_done, False)
            return
        r.detections.append(d)
        d.timer = self.clock.call_later(self.spec.detect_time,
                                        lambda: self._end_detection(robot_id, d, None))

    def _end_detection(self, robot_id: str, d: _Detection, forced: bool | None) -> None:
        if not d.active:
            return
        d.active = False
        r = self.robots[robot_id]
        r.detections.remove(d)
        if forced is not None:
            if d.timer is not None:
                d.timer.cancel()
            self._later(d.on_done, forced)
            return
        target = self.target_near(d.point)
        found, why = False, "absent"
        if math.dist(r.position, d.point) > self.reach + 1e-9:
            why = "out of reach"
        elif target is not None:
            if not self._works(robot_id, CAMERA):
                why = "camera malfunction"
            elif self.rng.random() < self.spec.detect_probability:
                found = True
            else:
                why = "missed"
        if found and target is not None:
            self._log("target_found", robot_id, target=target.id, x=d.point[0], y=d.point[1])
        else:
            self._log("target_not_found", robot_id, x=d.point[0], y=d.point[1], reason=why)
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
                path = self._robot_map(robot_id).path(r.position, dst)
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
        """A degraded skill works on each use with probability equal to its condition."""
        c = self.robots[robot_id].degraded.get(skill)
        if c is None or self.rng.random() < c:
            return True
        self._log("skill_malfunction", robot_id, skill=skill)
        return False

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
        """The robot's self-test of a skill (`World.condition_of`): None while nominal."""
        return self.world.condition_of(self.robot_id, skill)

    def carrying(self) -> str | None:
        m = self.world.robots[self.robot_id].motion
        return m.carrying if m is not None else None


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
