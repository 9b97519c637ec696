"""What a robot derives from its own knowledge base: its map as a grid, its costs, its rates.

These are plain functions over one robot's KB, used by the agents that need them (success-rate
calculation, re-allocation checks, planning). Robots that know the same map share one `Grid`
object through `GridCache` (keyed by the map's content), which is only a cache: each still plans
on exactly what its own KB holds.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from bnmrta.core.domain import Box, MapSpec, Mission, Point, Robot, Task
from bnmrta.core.inference import success_rate_matrix
from bnmrta.core.tables import FloatArray, TableSet
from bnmrta.kb import KnowledgeBase
from bnmrta.rates import mission_grid
from bnmrta.world.grid import Grid, PlanningError


class GridCache:
    """Grids by known-map content; the base map is the mission's (known obstacles only)."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        base = mission_grid(mission)
        self.spec: MapSpec = base.spec
        self._grids: dict[tuple[tuple[float, float, float, float], ...], Grid] = {(): base}
        self._stacks: dict[tuple[int, tuple[Point, ...]], np.ndarray[Any, Any]] = {}
        self._asked: set[tuple[int, tuple[Point, ...]]] = set()
        self._legs: dict[tuple[int, Point, Point], float] = {}

    def grid(self, kb: KnowledgeBase) -> Grid:
        return self.grid_of(kb.obstacles())

    def grid_of(self, obstacles: Sequence[Box]) -> Grid:
        """The grid of the base map plus these obstacles."""
        key = tuple(sorted((b.min[0], b.min[1], b.max[0], b.max[1]) for b in obstacles))
        g = self._grids.get(key)
        if g is None:
            g = Grid(self.spec)
            g.add_obstacles(obstacles)
            self._grids[key] = g
        return g

    def warm(self, kb: KnowledgeBase, tasks: Sequence[Task]) -> None:
        """Compute the distance fields to every task's target on the map `kb` knows now, ahead
        of the first announcements (a live robot process, before its mission starts): the same
        fields its bids would compute on demand, so the same rates, without a path search per
        target while the whole team is bidding at once."""
        grid = self.grid(kb)
        for t in tasks:
            with contextlib.suppress(PlanningError):   # a target inside an obstacle
                grid.distance_field((float(t.target[0]), float(t.target[1])))

    def fields(self, grid: Grid, goals: tuple[Point, ...]) -> np.ndarray[Any, Any] | None:
        """The distance fields of several goals stacked (goals x nx x ny; inf where a goal is
        inside an obstacle) once a second caller asks for the same goals, else None.

        Why: in simulation every robot's bid reads the same goals from one shared cache, so one
        stack serves them all; a live robot process asks once per announcement, and copying
        every field into a stack would cost more than reading the few cells it needs."""
        key = (id(grid), goals)
        st = self._stacks.get(key)
        if st is None:
            if key not in self._asked:
                if len(self._asked) > 64:
                    self._asked.clear()
                self._asked.add(key)
                return None
            if len(self._stacks) > 8:
                self._stacks.clear()
            st = np.full((len(goals), grid.nx, grid.ny), math.inf)
            for k, goal in enumerate(goals):
                with contextlib.suppress(PlanningError):   # a goal inside an obstacle
                    st[k] = grid.distance_field(goal)
            self._stacks[key] = st
        return st

    def leg(self, grid: Grid, a: Point, b: Point) -> float:
        """Path length between two fixed points (a delivery leg), cached."""
        key = (id(grid), a, b)
        if key not in self._legs:
            try:
                self._legs[key] = grid.distance(a, b)
            except PlanningError:
                self._legs[key] = math.inf
        return self._legs[key]


def path_length(grid: Grid, start: Point, goal: Point) -> float:
    """Shortest-path length from a continuous `start`: the best lattice corner around it plus
    the straight bit to it (so a robot between grid points is costed where it really is)."""
    try:
        field_ = grid.distance_field(goal)
    except PlanningError:
        return math.inf
    (x0, y0), (x1, y1) = grid.spec.bounds
    res = grid.spec.resolution
    fx = (min(max(start[0], x0), x1) - x0) / res
    fy = (min(max(start[1], y0), y1) - y0) / res
    best = math.inf
    for i in {math.floor(fx + 1e-9), math.ceil(fx - 1e-9)}:
        for j in {math.floor(fy + 1e-9), math.ceil(fy - 1e-9)}:
            if 0 <= i < grid.nx and 0 <= j < grid.ny and not grid.blocked[i, j]:
                d = float(field_[i, j]) + math.hypot(fx - i, fy - j) * res
                best = min(best, d)
    return best


def fixed_costs(mission: Mission, robot: Robot) -> dict[str, float]:
    """The mission's `costs:` for this robot, which hold only at its start position: they are
    the travel times from there (Chapter 9's map exists only as a picture, so its start costs
    are read back from the printed tables); once it moves, the planner prices its way."""
    fixed = mission.costs.get(robot.id)
    if not fixed:
        return {}
    start = next((r.position for r in mission.robots if r.id == robot.id), None)
    if start is None or math.dist(start, robot.position) > 1e-6:
        return {}
    return fixed


def task_cost(mission: Mission, grid: Grid, robot: Robot, task: Task) -> float:
    """Cost D in seconds (path / speed + work time); `fixed_costs` override it."""
    fixed = fixed_costs(mission, robot)
    if task.id in fixed:
        return fixed[task.id]
    d = path_length(grid, robot.position, task.target)
    if task.deliver_to is not None and math.isfinite(d):
        try:
            d += grid.distance(task.target, task.deliver_to)
        except PlanningError:
            d = math.inf
    return d / robot.speed + task.work_time


def task_costs(mission: Mission, grids: GridCache, grid: Grid, robot: Robot,
               tasks: Sequence[Task]) -> FloatArray:
    """`task_cost` for many tasks at once (the same numbers, vectorised over the tasks)."""
    if not tasks:
        return np.zeros(0)
    goals = tuple((float(t.target[0]), float(t.target[1])) for t in tasks)
    (x0, y0), (x1, y1) = grid.spec.bounds
    res = grid.spec.resolution
    fx = (min(max(robot.position[0], x0), x1) - x0) / res
    fy = (min(max(robot.position[1], y0), y1) - y0) / res
    # the free lattice points around the robot, and the straight step to each
    near = [(i, j, math.hypot(fx - i, fy - j) * res)
            for i in {math.floor(fx + 1e-9), math.ceil(fx - 1e-9)}
            for j in {math.floor(fy + 1e-9), math.ceil(fy - 1e-9)}
            if 0 <= i < grid.nx and 0 <= j < grid.ny and not grid.blocked[i, j]]
    best = np.full(len(tasks), math.inf)
    stack = grids.fields(grid, goals)
    if stack is not None:
        for i, j, step in near:
            best = np.minimum(best, stack[:, i, j] + step)
    else:
        for k, goal in enumerate(goals):
            try:
                f = grid.distance_field(goal)
            except PlanningError:   # a goal inside an obstacle
                continue
            best[k] = min((float(f[i, j]) + step for i, j, step in near), default=math.inf)
    out = np.empty(len(tasks))
    fixed = fixed_costs(mission, robot)
    for k, t in enumerate(tasks):
        if t.id in fixed:
            out[k] = fixed[t.id]
            continue
        d = float(best[k])
        if t.deliver_to is not None and math.isfinite(d):
            d += grids.leg(grid, (float(t.target[0]), float(t.target[1])),
                           (float(t.deliver_to[0]), float(t.deliver_to[1])))
        out[k] = d / robot.speed + t.work_time
    return out


def own_rates(kb: KnowledgeBase, robot_id: str, tasks: Sequence[Task], mission: Mission,
              tables: TableSet, grids: GridCache) -> tuple[Robot, FloatArray, FloatArray]:
    """The robot's success rate for each task, from what its KB knows now."""
    robot = kb.robot(robot_id)
    grid = grids.grid(kb)
    travel = task_costs(mission, grids, grid, robot, tasks)[None, :]
    rates = success_rate_matrix([robot], list(tasks), tables, travel)[0]
    return robot, rates, travel[0]
