"""From a mission to its success-rate matrix: tables, travel costs, then the exact query.

This is the glue between the pure core (`bnmrta.core.inference`) and its inputs: the table set
named by the mission and the travel times from the grid planner, with the mission's `costs:`
overriding the planner per robot-task pair.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bnmrta.core.domain import Mission, Point, Robot, Task
from bnmrta.core.inference import success_rate_matrix
from bnmrta.core.tables import FloatArray, TableSet
from bnmrta.io.tables_file import load_tables
from bnmrta.world.grid import Grid


@dataclass(frozen=True)
class RateTable:
    """A robots x tasks success-rate table with its labels (one row per robot)."""

    robots: tuple[str, ...]
    tasks: tuple[str, ...]
    rates: FloatArray
    travel_seconds: FloatArray

    def to_json_dict(self) -> dict[str, object]:
        return {"robots": list(self.robots), "tasks": list(self.tasks),
                "success_rate": self.rates.tolist()}


def mission_tables(mission: Mission, override: str | None = None) -> TableSet:
    base = mission.extra.get("base_dir")
    return load_tables(override or mission.cpts, base_dir=base)


def mission_grid(mission: Mission) -> Grid:
    if mission.map is not None:
        return Grid(mission.map)
    xs = [r.position[0] for r in mission.robots] + [t.target[0] for t in mission.tasks]
    ys = [r.position[1] for r in mission.robots] + [t.target[1] for t in mission.tasks]
    pad = 5.0
    lo = (math.floor(min(xs) - pad), math.floor(min(ys) - pad))
    hi = (math.ceil(max(xs) + pad), math.ceil(max(ys) + pad))
    return Grid.open_area((lo, hi))


def task_path_length(grid: Grid, start: Point, task: Task) -> float:
    """Inches to drive for a task: to its target, then on to `deliver_to` when it has one."""
    d = grid.distance(start, task.target)
    if task.deliver_to is not None:
        d += grid.distance(task.target, task.deliver_to)
    return d


def fixed_cost(mission: Mission, robot: Robot, task: Task, position: Point) -> float | None:
    """The mission's `costs:` entry for the pair, which holds only at the robot's start."""
    row = mission.costs.get(robot.id)
    if row is None or task.id not in row:
        return None
    start = mission.robot(robot.id).position
    if math.dist(start, position) > 1e-9:
        return None
    return row[task.id]


def travel_seconds(mission: Mission, robots: Sequence[Robot], tasks: Sequence[Task],
                   grid: Grid | None = None,
                   positions: Sequence[Point] | None = None) -> FloatArray:
    """Cost D in seconds: path length / speed + the task's work time. `costs:` overrides the
    planner for a robot still at its start position."""
    g = grid or mission_grid(mission)
    pos = list(positions) if positions is not None else [r.position for r in robots]
    out = np.empty((len(robots), len(tasks)))
    for j, t in enumerate(tasks):
        fixed = [fixed_cost(mission, r, t, pos[i]) for i, r in enumerate(robots)]
        need = [i for i, c in enumerate(fixed) if c is None]
        if need:
            dist = g.distances([pos[i] for i in need], t.target)
            if t.deliver_to is not None:
                dist = dist + g.distance(t.target, t.deliver_to)
            for i, dd in zip(need, dist, strict=True):
                out[i, j] = dd / robots[i].speed + t.work_time
        for i, c in enumerate(fixed):
            if c is not None:
                out[i, j] = c
    return out


def mission_rates(mission: Mission, tasks: Sequence[Task] | None = None, *,
                  tables: TableSet | None = None, grid: Grid | None = None) -> RateTable:
    """Success rates of `tasks` (default: those released at the start) for the whole team."""
    offered = tuple(mission.released_at_start if tasks is None else tasks)
    ts = tables or mission_tables(mission)
    travel = travel_seconds(mission, mission.robots, offered, grid)
    rates = success_rate_matrix(mission.robots, offered, ts, travel)
    return RateTable(tuple(r.id for r in mission.robots), tuple(t.id for t in offered),
                     rates, travel)
