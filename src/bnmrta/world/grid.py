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

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from bnmrta.core.domain import Box, MapSpec, Mission, Point

SQRT2 = math.sqrt(2.0)
_STEPS = ((1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
          (1, 1, SQRT2), (1, -1, SQRT2), (-1, 1, SQRT2), (-1, -1, SQRT2))


class PlanningError(ValueError):
    """A point off the map or inside an obstacle."""


@dataclass
class Grid:
    """An occupancy grid over `MapSpec.bounds` with one node per lattice point."""

    spec: MapSpec
    blocked: NDArray[np.bool_] = field(init=False)
    _graph: csr_matrix | None = field(init=False, default=None, repr=False)
    _cache: dict[tuple[int, int], NDArray[np.float64]] = field(init=False, default_factory=dict,
                                                               repr=False)

    def __post_init__(self) -> None:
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
    def _mark(self, box: Box) -> None:
        """Block every lattice point strictly inside the box or on its boundary."""
        (x0, y0) = self.spec.bounds[0]
        res = self.spec.resolution
        i0 = max(math.ceil((box.min[0] - x0) / res - 1e-9), 0)
        i1 = min(math.floor((box.max[0] - x0) / res + 1e-9), self.nx - 1)
        j0 = max(math.ceil((box.min[1] - y0) / res - 1e-9), 0)
        j1 = min(math.floor((box.max[1] - y0) / res + 1e-9), self.ny - 1)
        if i0 <= i1 and j0 <= j1:
            self.blocked[i0:i1 + 1, j0:j1 + 1] = True

    def add_obstacles(self, boxes: Iterable[Box]) -> bool:
        """Block more cells (a newly sensed obstacle); True when anything changed."""
        before = int(self.blocked.sum())
        for b in boxes:
            self._mark(b)
        changed = int(self.blocked.sum()) != before
        if changed:
            self._graph = None
            self._cache.clear()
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
        if self._graph is not None:
            return self._graph
        nx, ny = self.nx, self.ny
        free = ~self.blocked
        idx = np.arange(nx * ny).reshape(nx, ny)
        rows, cols, w = [], [], []
        for dx, dy, cost in _STEPS:
            xs = slice(max(0, -dx), nx - max(0, dx))
            ys = slice(max(0, -dy), ny - max(0, dy))
            xt = slice(max(0, dx), nx - max(0, -dx))
            yt = slice(max(0, dy), ny - max(0, -dy))
            ok = free[xs, ys] & free[xt, yt]
            if dx and dy:  # no corner cutting: both orthogonal neighbours must be free
                ok &= free[xt, ys] & free[xs, yt]
            rows.append(idx[xs, ys][ok])
            cols.append(idx[xt, yt][ok])
            w.append(np.full(int(ok.sum()), cost * self.spec.resolution))
        self._graph = csr_matrix((np.concatenate(w), (np.concatenate(rows),
                                                      np.concatenate(cols))),
                                 shape=(nx * ny, nx * ny))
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

    def distance(self, start: Point, goal: Point) -> float:
        i, j = self.cell(start)
        return float(self.distance_field(goal)[i, j])

    def distances(self, starts: Sequence[Point], goal: Point) -> NDArray[np.float64]:
        field_ = self.distance_field(goal)
        cells = [self.cell(p) for p in starts]
        return np.array([field_[c] for c in cells], dtype=np.float64)

    def path(self, start: Point, goal: Point) -> list[Point]:
        """The lattice points of a shortest path from `start` to `goal` (inclusive)."""
        field_ = self.distance_field(goal)
        cur = self.cell(start)
        if not math.isfinite(field_[cur]):
            raise PlanningError(f"no collision-free path from {tuple(start)} to {tuple(goal)}")
        out = [self.point(cur)]
        goal_c = self.cell(goal)
        free = ~self.blocked
        while cur != goal_c:
            best, best_v = cur, math.inf
            for dx, dy, cost in _STEPS:
                nxt = (cur[0] + dx, cur[1] + dy)
                if not (0 <= nxt[0] < self.nx and 0 <= nxt[1] < self.ny) or not free[nxt]:
                    continue
                if dx and dy and not (free[cur[0] + dx, cur[1]] and free[cur[0], cur[1] + dy]):
                    continue
                v = field_[nxt] + cost * self.spec.resolution
                if v < best_v:
                    best, best_v = nxt, v
            if best == cur or not field_[best] < field_[cur]:  # pragma: no cover - exact field
                raise PlanningError("path extraction stalled")
            cur = best
            out.append(self.point(cur))
        return out


def mission_grid(mission: Mission) -> Grid:
    """The planners' initial grid of a mission: its map with the obstacles known at the start,
    or, without a map, the open area `Mission.planning_map` gives (the same area the mission's
    validation checks points against)."""
    return Grid(mission.planning_map())
