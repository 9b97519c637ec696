"""Shortest collision-free paths on an 8-connected occupancy grid.

Straight steps cost one cell, diagonal steps sqrt(2) cells, so in open space the path length is
the octile distance (docs/reproducing.md §2.3: Euclidean distance breaks the thesis's numbers).
A diagonal step may not cut the corner of an obstacle. One Dijkstra run from a goal gives the
distance from every cell, so a task's cost for a whole team costs one search
(scipy.sparse.csgraph's compiled Dijkstra on the grid graph).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from bnmrta.core.domain import Box, MapSpec, Mission, Point

SQRT2 = math.sqrt(2.0)
_STEPS = ((1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
          (1, 1, SQRT2), (1, -1, SQRT2), (-1, 1, SQRT2), (-1, -1, SQRT2))


_Layout = tuple[NDArray[np.signedinteger], NDArray[np.float64]]
_LAYOUTS: dict[tuple[int, int, float], _Layout] = {}


def _layout(nx: int, ny: int, resolution: float) -> _Layout:
    """Every edge a grid of this shape could have, flat by node then step (`_STEPS` order):
    its target node and its cost in inches (one pair of arrays per shape, never changed)."""
    key = (nx, ny, resolution)
    got = _LAYOUTS.get(key)
    if got is None:
        dtype = np.int32 if nx * ny * len(_STEPS) < 2**31 else np.int64
        idx = np.arange(nx * ny, dtype=dtype).reshape(nx, ny)
        target = np.empty((nx, ny, len(_STEPS)), dtype=dtype)
        cost = np.empty((nx, ny, len(_STEPS)))
        for k, (dx, dy, c) in enumerate(_STEPS):
            target[:, :, k] = idx + dx * ny + dy
            cost[:, :, k] = c * resolution
        target.flags.writeable = cost.flags.writeable = False
        got = _LAYOUTS[key] = (target.ravel(), cost.ravel())
    return got


class PlanningError(ValueError):
    """A point off the map or inside an obstacle."""


@dataclass
class Grid:
    """An occupancy grid over `MapSpec.bounds` with one node per lattice point."""

    spec: MapSpec
    blocked: NDArray[np.bool_] = field(init=False)
    # (the fields below are set in `__post_init__`, not by defaults, which a mypyc-compiled
    # dataclass leaves unset for `init=False` fields)
    _graph: csr_matrix | None = field(init=False, repr=False)
    _cache: dict[tuple[int, int], NDArray[np.float64]] = field(init=False, repr=False)
    #: bounded fields (`field_within`) by goal cell, with their bound
    _near: dict[tuple[int, int], tuple[float, NDArray[np.float64]]] = field(init=False,
                                                                           repr=False)
    #: what callers derived from the blocked points (`bnmrta.world.travel.one_corners`),
    #: cleared with the searches whenever a point is blocked
    derived: dict[Any, Any] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._graph = None
        self._cache = {}
        self._near = {}
        self.derived = {}
        (x0, y0), (x1, y1) = self.spec.bounds
        res = self.spec.resolution
        self.nx = round((x1 - x0) / res) + 1
        self.ny = round((y1 - y0) / res) + 1
        self.blocked = np.zeros((self.nx, self.ny), dtype=bool)
        for box in self.spec.obstacles:
            if box.known and box.appears_at == 0.0:
                self._mark(box)

    @classmethod
    def open_area(cls, bounds: tuple[Point, Point]) -> Grid:
        return cls(MapSpec(bounds=bounds))

    # ------------------------------------------------------------------ geometry
    def _mark(self, box: Box) -> bool:
        """Block every lattice point strictly inside the box or on its boundary; True when
        one of them was free."""
        (x0, y0) = self.spec.bounds[0]
        res = self.spec.resolution
        i0 = max(math.ceil((box.min[0] - x0) / res - 1e-9), 0)
        i1 = min(math.floor((box.max[0] - x0) / res + 1e-9), self.nx - 1)
        j0 = max(math.ceil((box.min[1] - y0) / res - 1e-9), 0)
        j1 = min(math.floor((box.max[1] - y0) / res + 1e-9), self.ny - 1)
        if i0 <= i1 and j0 <= j1:
            part = self.blocked[i0:i1 + 1, j0:j1 + 1]
            if not part.all():
                part[...] = True
                return True
        return False

    def add_obstacles(self, boxes: Iterable[Box]) -> bool:
        """Block more cells (a newly sensed obstacle); True when anything changed."""
        changed = False
        for b in boxes:
            changed |= self._mark(b)
        if changed:
            self._graph = None
            self._cache.clear()
            self._near.clear()
            self.derived.clear()
        return changed

    def cell(self, p: Point) -> tuple[int, int]:
        (x0, y0), (x1, y1) = self.spec.bounds
        if not (x0 - 1e-9 <= p[0] <= x1 + 1e-9 and y0 - 1e-9 <= p[1] <= y1 + 1e-9):
            raise PlanningError(f"point {tuple(p)} is outside the map bounds "
                                f"{[list(b) for b in self.spec.bounds]}")
        res = self.spec.resolution
        return round((p[0] - x0) / res), round((p[1] - y0) / res)

    def point(self, c: tuple[int, int]) -> Point:
        (x0, y0) = self.spec.bounds[0]
        res = self.spec.resolution
        return (x0 + c[0] * res, y0 + c[1] * res)

    def is_free(self, p: Point) -> bool:
        i, j = self.cell(p)
        return not bool(self.blocked[i, j])

    # ------------------------------------------------------------------ search
    def _build(self) -> csr_matrix:
        """The grid graph in CSR form, built row by row: node i's edges are its free
        neighbours in `_STEPS` order (a diagonal only when both orthogonal neighbours are free,
        no corner cutting). Every step has its reverse with the same cost and the same four
        cells checked, so the graph is symmetric (tests/world/test_grid.py checks it).

        The edges' targets and costs of every node and step depend on the grid's shape alone
        (`_layout`); a grid only picks the open ones: every newly sensed obstacle makes a new
        grid, and its graph is built again before its first search."""
        if self._graph is not None:
            return self._graph
        nx, ny = self.nx, self.ny
        n = nx * ny
        free = ~self.blocked
        pad = np.zeros((nx + 2, ny + 2), dtype=bool)     # off the map counts as blocked
        pad[1:-1, 1:-1] = free
        ok = np.empty((len(_STEPS), nx, ny), dtype=bool)
        for k, (dx, dy, _) in enumerate(_STEPS):
            np.logical_and(free, pad[1 + dx:nx + 1 + dx, 1 + dy:ny + 1 + dy], out=ok[k])
            if dx and dy:
                ok[k] &= pad[1 + dx:nx + 1 + dx, 1:ny + 1]
                ok[k] &= pad[1:nx + 1, 1 + dy:ny + 1 + dy]
        by_node = np.ascontiguousarray(ok.transpose(1, 2, 0))     # (nx, ny, steps)
        open_ = by_node.reshape(-1)                                # by node * 8 + step
        target, cost = _layout(nx, ny, self.spec.resolution)
        indptr = np.zeros(n + 1, dtype=target.dtype)
        # a node's eight flags are eight bytes of 0 or 1: their bits counted, its degree
        np.cumsum(np.bitwise_count(by_node.view(np.uint64).reshape(n)), out=indptr[1:])
        self._graph = csr_matrix((cost[open_], target[open_], indptr), shape=(n, n))
        return self._graph

    def distance_field(self, goal: Point) -> NDArray[np.float64]:
        """Path length (inches) from every lattice point to `goal`; inf where unreachable."""
        c = self.cell(goal)
        if self.blocked[c]:
            raise PlanningError(f"point {tuple(goal)} lies inside an obstacle")
        if c not in self._cache:
            src = c[0] * self.ny + c[1]
            # the graph holds both directions of every step (the same weight each way), so
            # the directed search gives the undirected distances, bit for bit, without
            # scipy symmetrising the graph on every call (4.3 -> 2.7 ms on a 121 x 121 grid:
            # a live robot computes one field per task added at run time)
            dist = dijkstra(self._build(), indices=src, directed=True)
            self._cache[c] = np.asarray(dist, dtype=np.float64).reshape(self.nx, self.ny)
        return self._cache[c]

    def known_field(self, goal: Point) -> NDArray[np.float64] | None:
        """The whole distance field to `goal` if it was searched already, else None."""
        return self._cache.get(self.cell(goal))

    def field_within(self, goal: Point, limit: float) -> NDArray[np.float64]:
        """The distance field to `goal` as far as `limit` inches: every value up to `limit` is
        the full field's to the last bit (a bounded Dijkstra settles those points through the
        same relaxations), inf beyond (or further: the full field when it is known, a bounded
        one kept from an earlier call with a larger bound).

        Why: a live robot bids on a task added at run time with its distance to the robot
        alone, and searching only as far as the robot costs a fraction of the whole map.

        >>> from bnmrta.core.domain import MapSpec
        >>> g = Grid(MapSpec(bounds=((0.0, 0.0), (10.0, 10.0))))
        >>> near = g.field_within((0.0, 0.0), 3.0)
        >>> float(near[2, 2]) == float(g.distance_field((0.0, 0.0))[2, 2]), float(near[9, 9])
        (True, inf)
        """
        c = self.cell(goal)
        if self.blocked[c]:
            raise PlanningError(f"point {tuple(goal)} lies inside an obstacle")
        full = self._cache.get(c)
        if full is not None:
            return full
        kept = self._near.get(c)
        if kept is None or kept[0] < limit:
            dist = dijkstra(self._build(), indices=c[0] * self.ny + c[1], directed=True,
                            limit=limit)
            kept = self._near[c] = (limit, np.asarray(dist, dtype=np.float64).reshape(
                self.nx, self.ny))
        return kept[1]

    def distance(self, start: Point, goal: Point) -> float:
        i, j = self.cell(start)
        return float(self.distance_field(goal)[i, j])

    def distances(self, starts: Sequence[Point], goal: Point) -> NDArray[np.float64]:
        field_ = self.distance_field(goal)
        cells = [self.cell(p) for p in starts]
        return np.array([field_[c] for c in cells], dtype=np.float64)

    def components(self) -> NDArray[np.int32]:
        """Each lattice point's connected component, as labels (nx x ny): two points are at a
        finite distance from each other exactly when they share a label (a blocked point,
        having no steps, is alone in its own). One pass over the graph instead of a field
        per goal, for a question of reachability only.

        >>> from bnmrta.core.domain import Box, MapSpec
        >>> g = Grid(MapSpec(bounds=((0.0, 0.0), (4.0, 4.0))))
        >>> _ = g.add_obstacles([Box(min=(1.5, -1.0), max=(2.5, 5.0))])    # a wall across
        >>> labels = g.components()
        >>> bool(labels[0, 0] == labels[1, 4]), bool(labels[0, 0] == labels[3, 0])
        (True, False)
        """
        # the graph is symmetric (`_build`), so its strong components are its components
        _, labels = connected_components(self._build(), directed=True, connection="strong")
        return np.asarray(labels, dtype=np.int32).reshape(self.nx, self.ny)

    def path(self, start: Point, goal: Point) -> list[Point]:
        """The lattice points of a shortest path from `start` to `goal` (inclusive)."""
        field_ = self.distance_field(goal)
        cur = self.cell(start)
        if not math.isfinite(field_[cur]):
            raise PlanningError(f"no collision-free path from {tuple(start)} to {tuple(goal)}")
        out = [self.point(cur)]
        goal_c = self.cell(goal)
        blocked, nx, ny, res = self.blocked, self.nx, self.ny, self.spec.resolution
        while cur != goal_c:
            i, j = cur
            # the 3 x 3 window around `cur` as plain numbers (off the map left out): the same
            # doubles, summed and compared as the arrays' scalars would be, without an array
            # look-up per neighbour (tests/world/test_grid.py compares it with the plain walk)
            i0, j0 = max(i - 1, 0), max(j - 1, 0)
            fw = field_[i0:i + 2, j0:j + 2].tolist()
            bw = blocked[i0:i + 2, j0:j + 2].tolist()
            ci, cj = i - i0, j - j0
            best, best_v = cur, math.inf
            for dx, dy, cost in _STEPS:
                a, b = i + dx, j + dy
                if not (0 <= a < nx and 0 <= b < ny) or bw[ci + dx][cj + dy]:
                    continue
                if dx and dy and (bw[ci + dx][cj] or bw[ci][cj + dy]):
                    continue
                v = fw[ci + dx][cj + dy] + cost * res
                if v < best_v:
                    best, best_v = (a, b), v
            if best == cur or not field_[best] < field_[cur]:  # pragma: no cover - exact field
                raise PlanningError("path extraction stalled")
            cur = best
            out.append(self.point(cur))
        return out


def path_still_open(old: Grid, new: Grid, field_: NDArray[np.float64], start: tuple[int, int],
                    goal: tuple[int, int]) -> bool:
    """Whether a shortest path from lattice point `start` to `goal` on `old` (whose distance
    field to `goal` is `field_`) uses no point or step that `new`, a grid blocking more points,
    blocks; then `new`'s distance from `start` is `old`'s to the last bit. False means "not
    shown" (another shortest path may still be open).

    Why exact: a field value is the least, over paths to the goal, of the path's edge costs
    summed in floating point from the goal outward (Dijkstra's relaxations), and the walk
    follows steps with field[next] + cost == field[here] exactly, so it is such a path with
    that very sum; `new`'s paths are some of `old`'s, so its least sum is no smaller, and this
    one is still among them."""
    res = old.spec.resolution
    nx, ny = old.nx, old.ny
    cur = start
    if new.blocked[cur]:
        return False
    while cur != goal:
        i, j = cur
        # the 3 x 3 windows around `cur` as plain numbers (see `Grid.path`)
        i0, j0 = max(i - 1, 0), max(j - 1, 0)
        fw = field_[i0:i + 2, j0:j + 2].tolist()
        ob = old.blocked[i0:i + 2, j0:j + 2].tolist()
        ci, cj = i - i0, j - j0
        here = fw[ci][cj]
        for dx, dy, cost in _STEPS:
            a, b = ci + dx, cj + dy
            if not (0 <= i + dx < nx and 0 <= j + dy < ny) or ob[a][b] or (
                    dx and dy and (ob[a][cj] or ob[ci][b])):
                continue
            if fw[a][b] + cost * res == here:      # a step of a shortest path
                break
        else:
            return False
        nb = new.blocked[i0:i + 2, j0:j + 2].tolist()
        if nb[a][b] or (dx and dy and (nb[a][cj] or nb[ci][b])):
            return False
        cur = (i + dx, j + dy)
    return True


def mission_grid(mission: Mission) -> Grid:
    """The planners' initial grid of a mission: its map with the obstacles known at the start,
    or, without a map, the open area `Mission.planning_map` gives (the same area the mission's
    validation checks points against)."""
    return Grid(mission.planning_map())
