"""Cost D of the task networks: the seconds a robot needs for a task, from wherever it stands.

One definition serves every caller (`bnmrta rates`, the simulated and the live robots' bids,
the planning agent's attempt records, the re-allocation check), so the rate a user is shown is
the rate the robot bids:

    D = (path length to the target [+ the delivery leg]) / speed + work time   (seconds)

* The path length is measured on the robot's grid (8-connected, octile steps; see
  `bnmrta.world.grid`) from the robot's *continuous* position: the best free lattice corner of
  the cell it stands in, plus the straight step from the robot to that corner. On a lattice
  point this is the distance field's value itself.
* Goals (targets, delivery points) are snapped to their lattice point, as the planner drives to
  them.
* A mission's `costs:` give a robot's D while it stands at its start position (Chapter 9's map
  exists only as a picture, so its start costs are read back from the printed tables); once it
  has moved, the planner prices its way.
* An unreachable goal (inside an obstacle, walled off) costs infinity.

`GridCache` keeps one `Grid` per known map so that robots knowing the same obstacles share
their distance fields (it is only a cache: each robot still plans on what its own KB holds).

Example: a robot 0.5 in off the lattice, 10 in from its target in open space, at 2 in/s.

>>> from bnmrta.core.domain import Mission, Robot, Task
>>> m = Mission(robots=[Robot(id="R1", skills=["driving"], battery=3.5, position=(0.5, 0.0))],
...             tasks=[Task(id="T1", skills=["driving"], target=(10.0, 0.0), work_time=1.0)])
>>> from bnmrta.world.grid import mission_grid
>>> travel_seconds(m, mission_grid(m), m.robots, m.tasks).tolist()
[[5.75]]
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bnmrta.core.domain import Box, MapSpec, Mission, Point, Robot, Task
from bnmrta.world.grid import Grid, PlanningError, mission_grid, path_still_open

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: how far (inches) a robot may be from its start position for the mission's `costs:` to hold
AT_START = 1e-6
#: a bounded search (`Grid.field_within`) reaches this factor times the octile distance, the
#: shortest any path can be, plus this many lattice steps; a detour longer than that costs the
#: whole field
NEAR_FACTOR = 1.25
NEAR_MARGIN = 3.0
#: the most positions a grid keeps the corners of (`one_corners`)
MAX_DERIVED = 256


def start_costs(mission: Mission, robot: Robot) -> dict[str, float]:
    """The mission's `costs:` row of this robot, or nothing once it left its start position."""
    row = mission.costs.get(robot.id)
    if not row:
        return {}
    start = next((r.position for r in mission.robots if r.id == robot.id), None)
    if start is None or math.dist(start, robot.position) > AT_START:
        return {}
    return row


def corners(grid: Grid, positions: Sequence[Point]) -> tuple[IntArray, IntArray, FloatArray]:
    """The lattice corners of the cell each position stands in, and the straight step to each.

    Returns index arrays (positions x 4) and the step lengths in inches, infinite for a corner
    that is off the map or blocked (a position on a lattice line has repeated corners)."""
    (x0, y0), (x1, y1) = grid.spec.bounds
    res = grid.spec.resolution
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    fx = (np.clip(pos[:, 0], x0, x1) - x0) / res
    fy = (np.clip(pos[:, 1], y0, y1) - y0) / res
    i_lo, i_hi = np.floor(fx + 1e-9), np.ceil(fx - 1e-9)
    j_lo, j_hi = np.floor(fy + 1e-9), np.ceil(fy - 1e-9)
    ci = np.stack([i_lo, i_lo, i_hi, i_hi], axis=1)
    cj = np.stack([j_lo, j_hi, j_lo, j_hi], axis=1)
    step = np.hypot(fx[:, None] - ci, fy[:, None] - cj) * res
    inside = (ci >= 0) & (ci < grid.nx) & (cj >= 0) & (cj < grid.ny)
    ii = np.clip(ci, 0, grid.nx - 1).astype(np.intp)
    jj = np.clip(cj, 0, grid.ny - 1).astype(np.intp)
    step = np.where(inside & ~grid.blocked[ii, jj], step, math.inf)
    return ii, jj, step


def one_corners(grid: Grid, position: Point) -> list[tuple[int, int, float]]:
    """`corners` of one position as plain numbers, the open ones only: (i, j, step) for each
    distinct corner that is on the map and free. The same floats as `corners` (the same
    operations on the same doubles, `np.hypot` on the same four values; tests/world/
    test_travel.py compares them over many random positions), without a dozen array calls
    on a 1 x 4 array for every bid of a robot.

    Kept on the grid by position (`Grid.derived`, cleared when a point is blocked): a robot
    that stands still bids from the same corners again. The list is shared: read it only."""
    key = ("corners", position[0], position[1])
    got: list[tuple[int, int, float]] | None = grid.derived.get(key)
    if got is None:
        if len(grid.derived) >= MAX_DERIVED:
            grid.derived.clear()
        got = grid.derived[key] = _one_corners(grid, position)
    return got


def _one_corners(grid: Grid, position: Point) -> list[tuple[int, int, float]]:
    """`one_corners`, computed."""
    (x0, y0), (x1, y1) = grid.spec.bounds
    res = grid.spec.resolution
    fx = (min(max(float(position[0]), x0), x1) - x0) / res
    fy = (min(max(float(position[1]), y0), y1) - y0) / res
    i_lo, i_hi = float(math.floor(fx + 1e-9)), float(math.ceil(fx - 1e-9))
    j_lo, j_hi = float(math.floor(fy + 1e-9)), float(math.ceil(fy - 1e-9))
    ci, cj = (i_lo, i_lo, i_hi, i_hi), (j_lo, j_hi, j_lo, j_hi)
    step = (np.hypot(np.array([fx - c for c in ci]), np.array([fy - c for c in cj]))
            * res).tolist()
    out: list[tuple[int, int, float]] = []
    blocked = grid.blocked
    for k in range(4):
        i, j = int(ci[k]), int(cj[k])
        if 0 <= i < grid.nx and 0 <= j < grid.ny and not blocked[i, j] \
                and (i, j, step[k]) not in out:
            out.append((i, j, step[k]))
    return out


def _field(grid: Grid, goal: Point) -> FloatArray | None:
    try:
        return grid.distance_field(goal)
    except PlanningError:    # a goal inside an obstacle (or off the map)
        return None


def _octile(grid: Grid, ii: IntArray, jj: IntArray, goal: tuple[int, int]) -> FloatArray:
    """The octile distance (inches) from lattice points to a goal's: no path is shorter."""
    di, dj = np.abs(ii - goal[0]), np.abs(jj - goal[1])
    return (np.maximum(di, dj) + (math.sqrt(2.0) - 1.0) * np.minimum(di, dj)) \
        * grid.spec.resolution


def _near_limit(grid: Grid, ii: IntArray, jj: IntArray, goal: tuple[int, int]) -> float:
    """How far (inches) a bounded search from `goal` must reach for these lattice points: the
    farthest one's octile distance times `NEAR_FACTOR`, plus `NEAR_MARGIN` steps."""
    return float(np.max(_octile(grid, ii, jj, goal))) * NEAR_FACTOR \
        + NEAR_MARGIN * grid.spec.resolution


def _near_lengths(grid: Grid, ii: IntArray, jj: IntArray, step: FloatArray,
                  goal: Point) -> FloatArray | None:
    """`path_lengths`' column of one goal from a search bounded just past the positions: the
    same floats (every corner that can give the least sum is within the bound when the least
    sum is below it; else the whole field decides). None when the goal is cut off."""
    try:
        c = grid.cell(goal)
    except PlanningError:
        return None
    whole = grid.known_field(goal)
    if whole is not None:       # warmed up, or searched whole before: no bound to work out
        return np.asarray(np.min(whole[ii, jj] + step, axis=1), dtype=np.float64)
    finite = np.isfinite(step)
    if not finite.any():
        return np.full(len(ii), math.inf)
    limit = _near_limit(grid, ii[finite], jj[finite], c)
    try:
        col = np.min(grid.field_within(goal, limit)[ii, jj] + step, axis=1)
    except PlanningError:
        return None
    if bool(np.all(col < limit)):
        return np.asarray(col, dtype=np.float64)
    f = _field(grid, goal)
    return None if f is None else np.asarray(np.min(f[ii, jj] + step, axis=1), dtype=np.float64)


def path_lengths(grid: Grid, positions: Sequence[Point], goals: Sequence[Point], *,
                 fields: NDArray[Any] | None = None, near: bool = False) -> FloatArray:
    """Shortest-path lengths (inches), positions x goals, from continuous positions.

    `fields` may hold the goals' distance fields stacked (goals x nx x ny, inf where a goal is
    inside an obstacle); without it each goal's field is read from the grid's cache, searched
    only as far as the positions with `near` (the same numbers: `Grid.field_within`)."""
    ii, jj, step = corners(grid, positions)
    out = np.full((len(ii), len(goals)), math.inf)
    for k, goal in enumerate(goals):
        if fields is None and near:
            col = _near_lengths(grid, ii, jj, step, goal)
            if col is not None:
                out[:, k] = col
            continue
        f = fields[k] if fields is not None else _field(grid, goal)
        if f is not None:
            out[:, k] = np.min(f[ii, jj] + step, axis=1)
    return out


def delivery_leg(grid: Grid, task: Task, *, near: bool = False) -> float:
    """Inches from the task's target to its delivery point (0 without one; inf if cut off);
    with `near`, from a search bounded just past the target (the same number)."""
    if task.deliver_to is None:
        return 0.0
    try:
        if near:
            i, j = grid.cell(task.target)
            goal = grid.cell(task.deliver_to)
            limit = _near_limit(grid, np.array([i]), np.array([j]), goal)
            value = float(grid.field_within(task.deliver_to, limit)[i, j])
            if value < limit:
                return value
        return grid.distance(task.target, task.deliver_to)
    except PlanningError:
        return math.inf


def travel_seconds(mission: Mission, grid: Grid, robots: Sequence[Robot],
                   tasks: Sequence[Task], *, cache: GridCache | None = None) -> FloatArray:
    """Cost D in seconds, robots x tasks (the module docstring says how it is measured).

    `cache`, when given, supplies stacked distance fields and delivery legs (same numbers,
    fewer look-ups when many robots bid on the same goals)."""
    if not tasks or not robots:
        return np.zeros((len(robots), len(tasks)))
    goals = tuple(_goal(t) for t in tasks)
    near = cache is not None and cache.one_robot
    if len(robots) == 1:
        return _one_robot_seconds(mission, grid, robots[0], tasks, goals, cache, near=near)
    fields = cache.fields(grid, goals) if cache is not None and not near else None
    length = path_lengths(grid, [r.position for r in robots], goals, fields=fields, near=near)
    legs = np.array([cache.leg(grid, t) if cache is not None else delivery_leg(grid, t)
                     for t in tasks])
    speed = np.array([r.speed for r in robots])[:, None]
    work = np.array([t.work_time for t in tasks])[None, :]
    out = np.asarray((length + legs[None, :]) / speed + work, dtype=np.float64)
    for i, r in enumerate(robots):
        fixed = start_costs(mission, r)
        for k, t in enumerate(tasks):
            if t.id in fixed:
                out[i, k] = fixed[t.id]
    return out


def _one_robot_seconds(mission: Mission, grid: Grid, robot: Robot, tasks: Sequence[Task],
                       goals: tuple[Point, ...], cache: GridCache | None, *,
                       near: bool = False) -> FloatArray:
    """`travel_seconds` of one robot in plain floats: the same operations in the same order
    on the same doubles (a bid's row is the row `bnmrta rates` shows for the team, tests/world/
    test_travel.py), without the array calls that cost more than the numbers for one robot.
    It reads four cells of each goal's field where the grid keeps it: no stack to copy; with
    `near`, of a field searched only as far as the robot (`_near_length`)."""
    open_corners = one_corners(grid, robot.position)
    fixed = start_costs(mission, robot)
    out: list[float] = []
    for task, goal in zip(tasks, goals, strict=True):
        if task.id in fixed:
            out.append(float(fixed[task.id]))
            continue
        if near:
            length = _near_length(grid, open_corners, goal)
        else:
            f = _field(grid, goal)
            length = math.inf if f is None else _least(f, open_corners)
        leg = cache.leg(grid, task) if cache is not None else delivery_leg(grid, task)
        out.append((length + leg) / robot.speed + task.work_time)
    return np.array([out], dtype=np.float64)


def cost_below(mission: Mission, grid: Grid, robot: Robot, task: Task,
               bound: float) -> float | None:
    """Cost D of one task for the robot (`travel_seconds`' float) when it is below `bound`
    seconds, else the exact cost or None; None means "`bound` or more" (unreachable too).

    Why: a re-allocation check on a newly sensed obstacle only asks whether the held task's
    cost moved into a higher bin. The search from the task reaches no farther than that bin's
    edge (`Grid.field_within`), where the whole field would cover the map; every length it
    finds below its bound is the whole field's to the last bit, and the one fallback, the
    mission's start costs, is read as `travel_seconds` reads it.

    >>> from bnmrta.world.grid import mission_grid
    >>> m = Mission(robots=[Robot(id="R1", skills=["driving"], battery=3.5, position=(0, 0))],
    ...             tasks=[Task(id="T1", skills=["driving"], target=(100.0, 0.0))])
    >>> g = mission_grid(m)
    >>> cost_below(m, g, m.robots[0], m.tasks[0], 60.0), cost_below(m, g, m.robots[0],
    ...                                                            m.tasks[0], 40.0)
    (50.0, None)
    """
    fixed = start_costs(mission, robot)
    if task.id in fixed or not math.isfinite(bound):
        return float(travel_seconds(mission, grid, [robot], [task])[0, 0])
    leg = delivery_leg(grid, task, near=True)
    if not math.isfinite(leg):
        return None
    speed, work = robot.speed, task.work_time
    # the least length (inches) whose cost reaches `bound`: every longer one costs as much
    # or more (each floating-point step of the cost is monotonic)
    limit = max((bound - work) * speed - leg, 0.0) * (1.0 + 1e-9) + 1e-9
    while (limit + leg) / speed + work < bound:
        limit = 2.0 * limit + 1.0
    goal = _goal(task)
    try:
        near = grid.field_within(goal, limit)
    except PlanningError:
        return None
    length = min((float(near[i, j]) + step for i, j, step in one_corners(grid, robot.position)),
                 default=math.inf)
    if length < limit:      # a corner within the bound gave it: the whole field's least sum
        return (length + leg) / speed + work
    return None


def _least(field_: FloatArray, open_corners: list[tuple[int, int, float]]) -> float:
    """The least field value plus step over the open corners (inf without one)."""
    return min((float(field_[i, j]) + step for i, j, step in open_corners), default=math.inf)


def _near_length(grid: Grid, open_corners: list[tuple[int, int, float]], goal: Point) -> float:
    """`_near_lengths` of one position (its `one_corners`) in plain floats: the same bound,
    the same searches, the same sums (tests/world/test_travel.py compares the two)."""
    try:
        c = grid.cell(goal)
    except PlanningError:
        return math.inf
    whole = grid.known_field(goal)
    if whole is not None:
        return _least(whole, open_corners)
    if not open_corners:
        return math.inf
    r2 = math.sqrt(2.0) - 1.0
    farthest = max((max(abs(i - c[0]), abs(j - c[1])) + r2 * min(abs(i - c[0]), abs(j - c[1])))
                   * grid.spec.resolution for i, j, _ in open_corners)
    limit = farthest * NEAR_FACTOR + NEAR_MARGIN * grid.spec.resolution
    try:
        length = _least(grid.field_within(goal, limit), open_corners)
    except PlanningError:
        return math.inf
    if length < limit:
        return length
    f = _field(grid, goal)
    return math.inf if f is None else _least(f, open_corners)


def same_cost(old: Grid, new: Grid, position: Point, task: Task) -> bool:
    """Whether the task's cost D from `position` is the same on `new` as on `old`, where `new`
    blocks every point `old` does and more (newly sensed obstacles): shown by the route the
    cost measures on `old` (the best corner, its path to the target, the delivery leg's path)
    being open on `new` (`grid.path_still_open`). False: not shown, compute it. Cheaper than
    the new grid's distance fields (a Dijkstra each)."""
    if bool((old.blocked & ~new.blocked).any()):
        return False
    f = _field(old, _goal(task))
    if f is None:
        return False
    best = best_corner(old, f, position)
    if best is None:
        return False
    target = old.cell(_goal(task))
    if not path_still_open(old, new, f, best, target):
        return False
    if task.deliver_to is None:
        return True
    try:
        leg = old.distance_field(task.deliver_to)
    except PlanningError:
        return False
    return path_still_open(old, new, leg, target, old.cell(task.deliver_to))


def best_corner(grid: Grid, field_: FloatArray, position: Point) -> tuple[int, int] | None:
    """The corner of the position's cell with the least field value plus step, the first of
    them as `corners`' argmin picks it (a blocked corner's sum is infinite there; `one_corners`
    leaves it out, with the same floats), or None when no sum is finite."""
    best, least = None, math.inf
    for i, j, step in one_corners(grid, position):
        v = float(field_[i, j]) + step
        if v < least:
            best, least = (i, j), v
    return best


def _goal(task: Task) -> Point:
    return (float(task.target[0]), float(task.target[1]))


class GridCache:
    """Grids by known-map content; the base map is the mission's (known obstacles only).

    `one_robot`: the cache serves one robot's bids (a live robot process), so the fields of
    goals not warmed up are searched only as far as the robot (`path_lengths`' `near`) and
    never stacked; a simulated team's shared cache searches whole fields, one for all."""

    def __init__(self, mission: Mission, *, one_robot: bool = False) -> None:
        self.mission = mission
        self.one_robot = one_robot
        base = mission_grid(mission)
        self.spec: MapSpec = base.spec
        self._grids: dict[tuple[tuple[float, float, float, float], ...], Grid] = {(): base}
        # the grids by the lattice points they block: obstacle lists that block the same
        # points (a wall sensed piece by piece, each scan clipping it differently) share one
        # grid and so its distance fields
        self._by_cells: dict[bytes, Grid] = {base.blocked.tobytes(): base}
        self._stacks: dict[tuple[int, tuple[Point, ...]], NDArray[Any]] = {}
        self._asked: set[tuple[int, tuple[Point, ...]]] = set()
        self._legs: dict[tuple[int, str], float] = {}
        # by source (a knowledge base): held, not weakly, as a cache lives no longer than the
        # team or robot whose knowledge bases it serves (and a compiled one takes no weak
        # references: docs/compiled.md)
        self._versions: dict[object, tuple[int, Grid]] = {}

    def grid_of(self, obstacles: Sequence[Box]) -> Grid:
        """The grid of the base map plus these obstacles."""
        key = tuple(sorted((b.min[0], b.min[1], b.max[0], b.max[1]) for b in obstacles))
        g = self._grids.get(key)
        if g is None:
            g = Grid(self.spec)
            g.add_obstacles(obstacles)
            g = self._grids[key] = self._by_cells.setdefault(g.blocked.tobytes(), g)
        return g

    def same_cells(self, grid: Grid) -> Grid | None:
        """The cache's grid that blocks the same lattice points as `grid` (a grid of this
        cache's map spec), or None."""
        return self._by_cells.get(grid.blocked.tobytes())

    def grid_at(self, source: object, version: int,
                obstacles: Callable[[], Sequence[Box]]) -> Grid:
        """`grid_of(obstacles())`, looked up by the source's map version: a knowledge base's
        `map_version` changes whenever its known map does, so while it stands still the
        grid is the one found last, without listing and sorting the obstacles again (every
        bid and re-allocation check asks)."""
        got = self._versions.get(source)
        if got is not None and got[0] == version:
            return got[1]
        grid = self.grid_of(obstacles())
        self._versions[source] = (version, grid)
        return grid

    def warm(self, obstacles: Sequence[Box], tasks: Sequence[Task]) -> None:
        """Compute the distance fields to every task's target on this known map ahead of the
        first announcements (a live robot process, before its mission starts): the fields its
        bids would compute on demand, without a path search per target while the whole team is
        bidding at once."""
        grid = self.grid_of(obstacles)
        for t in tasks:
            with contextlib.suppress(PlanningError):   # a target inside an obstacle
                grid.distance_field(_goal(t))

    def fields(self, grid: Grid, goals: tuple[Point, ...]) -> NDArray[Any] | None:
        """The distance fields of several goals stacked (goals x nx x ny; inf where a goal is
        inside an obstacle) once a second caller asks for the same goals, else None.

        Why: a team's costs on one shared cache read the same goals again and again, so one
        stack serves them all; one robot's costs (every bid) read four cells per goal from the
        grid's own fields, and copying every field into a stack would cost more."""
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
                f = _field(grid, goal)
                if f is not None:
                    st[k] = f
            self._stacks[key] = st
        return st

    def leg(self, grid: Grid, task: Task) -> float:
        """`delivery_leg`, cached per grid and task."""
        key = (id(grid), task.id)
        if key not in self._legs:
            self._legs[key] = delivery_leg(grid, task, near=self.one_robot)
        return self._legs[key]
