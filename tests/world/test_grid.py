"""The 8-connected grid planner: octile distances, obstacles, no corner cutting, paths."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from bnmrta.core.domain import Box, MapSpec
from bnmrta.world.grid import _STEPS, Grid, PlanningError, path_still_open

OPEN = MapSpec(bounds=((-30, -30), (30, 30)))


@pytest.mark.parametrize(("a", "b", "want"), [
    ((10, 10), (20, 20), 10 * math.sqrt(2)),
    ((0, -10), (20, 20), 20 * math.sqrt(2) + 10),
    ((-10, 10), (20, -20), 30 * math.sqrt(2)),
    ((3, 4), (3, 4), 0.0),
])
def test_open_area_is_octile(a: tuple[float, float], b: tuple[float, float],
                             want: float) -> None:
    assert Grid(OPEN).distance(a, b) == pytest.approx(want, abs=1e-9)


def test_wall_forces_detour_and_no_corner_cutting() -> None:
    wall = MapSpec(bounds=((0, 0), (20, 20)), obstacles=(Box(min=(9, 0), max=(11, 15)),))
    g = Grid(wall)
    d = g.distance((5, 5), (15, 5))
    # around the top of the wall (y=16): up 11 rows then across, diagonals where allowed
    assert d > 10 + 1e-9
    path = g.path((5, 5), (15, 5))
    assert path[0] == (5, 5) and path[-1] == (15, 5)
    assert all(g.is_free(p) for p in path)
    length = sum(math.dist(p, q) for p, q in itertools.pairwise(path))
    assert length == pytest.approx(d)
    assert max(p[1] for p in path) >= 16


def test_unreachable_and_bad_points() -> None:
    boxed = MapSpec(bounds=((0, 0), (10, 10)), obstacles=(Box(min=(3, 3), max=(7, 7)),))
    g = Grid(boxed)
    with pytest.raises(PlanningError, match="inside an obstacle"):
        g.distance((0, 0), (5, 5))
    with pytest.raises(PlanningError, match="outside the map"):
        g.distance((0, 0), (50, 5))
    ring = MapSpec(bounds=((0, 0), (10, 10)), obstacles=(
        Box(min=(2, 2), max=(8, 2.5)), Box(min=(2, 7.5), max=(8, 8)),
        Box(min=(2, 2), max=(2.5, 8)), Box(min=(7.5, 2), max=(8, 8))))
    g = Grid(ring)
    assert math.isinf(g.distance((0, 0), (5, 5)))
    with pytest.raises(PlanningError, match="no collision-free path"):
        g.path((0, 0), (5, 5))


def test_new_obstacle_changes_distances() -> None:
    g = Grid(OPEN)
    before = g.distance((0, 0), (10, 0))
    assert g.add_obstacles([Box(min=(4, -5), max=(6, 5))])
    assert g.distance((0, 0), (10, 0)) > before
    assert not g.add_obstacles([Box(min=(4, -5), max=(6, 5))])


def _reference_graph(g: Grid) -> list[tuple[int, int, float]]:
    """The grid graph's edges written out cell by cell from the rules (8 steps, octile costs,
    no step off the map or into a blocked point, no corner cutting)."""
    edges = []
    for i, j in itertools.product(range(g.nx), range(g.ny)):
        if g.blocked[i, j]:
            continue
        for dx, dy in itertools.product((-1, 0, 1), repeat=2):
            a, b = i + dx, j + dy
            if (dx, dy) == (0, 0) or not (0 <= a < g.nx and 0 <= b < g.ny) or g.blocked[a, b]:
                continue
            if dx and dy and (g.blocked[a, j] or g.blocked[i, b]):
                continue
            edges.append((i * g.ny + j, a * g.ny + b,
                          (math.sqrt(2.0) if dx and dy else 1.0) * g.spec.resolution))
    return sorted(edges)


@pytest.mark.parametrize("seed", range(6))
def test_the_graph_is_the_rules_and_symmetric(seed: int) -> None:
    # The distance fields search the graph as directed from the goal, which gives the
    # undirected distances only because every edge has its reverse at the same cost.
    rng = np.random.default_rng(seed)
    res = float(rng.choice([0.5, 1.0, 2.0]))
    spec = MapSpec(bounds=((0, 0), (float(rng.integers(6, 16)), float(rng.integers(6, 16)))),
                   resolution=res)
    g = Grid(spec)
    g.add_obstacles([Box(min=(float(x), float(y)), max=(float(x + w), float(y + h)))
                     for x, y, w, h in rng.uniform(0, 8, (int(rng.integers(0, 6)), 4))])
    graph = g._build().tocoo()
    got = sorted(zip(graph.row.tolist(), graph.col.tolist(), graph.data.tolist(), strict=True))
    assert got == _reference_graph(g)
    assert (graph != graph.T).nnz == 0


@pytest.mark.parametrize("seed", range(4))
def test_fields_equal_an_undirected_search(seed: int) -> None:
    # To the last bit, from every free goal of a random map.
    rng = np.random.default_rng(100 + seed)
    g = Grid(MapSpec(bounds=((0, 0), (24, 20))))
    g.add_obstacles([Box(min=(float(x), float(y)), max=(float(x + w), float(y + h)))
                     for x, y, w, h in rng.uniform(0, 12, (8, 4))])
    graph = g._build()
    for c in zip(*np.nonzero(~g.blocked), strict=True):
        want = dijkstra(graph, indices=int(c[0]) * g.ny + int(c[1]), directed=False)
        assert np.array_equal(g.distance_field(g.point((int(c[0]), int(c[1])))).ravel(), want)


def test_distance_fields_are_the_undirected_search_bit_for_bit() -> None:
    """The field is searched on the directed graph (faster: scipy need not symmetrise it),
    which holds every step both ways with one weight, so the distances are the undirected
    search's exactly: same floats, hence the same rates and allocations as before. Checked
    on a map with obstacles, a sensed one added, from 60 goals spread over it (free ones)."""
    import numpy as np
    from scipy.sparse.csgraph import dijkstra

    spec = MapSpec(bounds=((-30, -30), (30, 30)), obstacles=(
        Box(min=(-20, -5), max=(10, -3)), Box(min=(12, -25), max=(14, 20))))
    g = Grid(spec)
    g.add_obstacles([Box(min=(-10, 5), max=(-8, 25))])
    graph = g._build()
    assert abs(graph - graph.T).max() == 0.0          # every step, both ways, one weight
    rng = np.random.default_rng(7)
    goals = [(float(x), float(y)) for x, y in rng.uniform(-30, 30, size=(200, 2))
             if g.is_free((float(x), float(y)))][:60]
    assert len(goals) == 60
    for goal in goals:
        i, j = g.cell(goal)
        want = dijkstra(graph, indices=i * g.ny + j, directed=False).reshape(g.nx, g.ny)
        assert np.array_equal(g.distance_field(goal), want)


@pytest.mark.parametrize("seed", range(4))
def test_a_bounded_field_is_the_whole_one_within_its_bound(seed: int) -> None:
    """From 20 free goals of a random map with walls, bounds from 0 to past the map: every
    value up to the bound is the whole field's to the last bit, everything beyond it inf; a
    smaller bound asked later is served from the kept field, a larger one searched anew, and
    a new obstacle forgets them."""
    rng = np.random.default_rng(200 + seed)
    g = Grid(MapSpec(bounds=((0, 0), (30, 24))))
    g.add_obstacles([Box(min=(float(x), float(y)), max=(float(x + w), float(y + h)))
                     for x, y, w, h in rng.uniform(0, 14, (8, 4))])
    free = list(zip(*np.nonzero(~g.blocked), strict=True))
    for k in rng.choice(len(free), 20, replace=False):
        goal = g.point((int(free[k][0]), int(free[k][1])))
        whole = Grid(g.spec)
        whole.blocked[...] = g.blocked
        full = whole.distance_field(goal)
        for limit in (0.0, 3.5, 11.0, 60.0):
            near = g.field_within(goal, limit)
            inside = full <= limit
            assert np.array_equal(near[inside], full[inside])
            assert bool(np.isinf(near[~inside]).all())
            assert g.field_within(goal, limit / 2) is near
        g._near.clear()
    g.field_within(goal, 5.0)
    assert g._near
    g.add_obstacles([Box(min=(29.0, 23.0), max=(30.0, 24.0))])
    assert not g._near
    with pytest.raises(PlanningError, match="inside an obstacle"):
        g.field_within((30.0, 24.0), 5.0)


def test_grids_of_one_shape_share_edges_not_costs_or_obstacles() -> None:
    # The edges' layout is kept per shape and resolution: grids of the same lattice with other
    # obstacles, or the same lattice size at another resolution, each get their own rules.
    coarse = Grid(MapSpec(bounds=((0, 0), (18, 18)), resolution=2.0))
    fine = Grid(MapSpec(bounds=((0, 0), (9, 9)), resolution=1.0))
    walled = Grid(MapSpec(bounds=((0, 0), (9, 9)), resolution=1.0))
    walled.add_obstacles([Box(min=(3.5, -1), max=(4.5, 7))])
    assert (coarse.nx, coarse.ny) == (fine.nx, fine.ny) == (walled.nx, walled.ny)
    for g in (fine, coarse, walled, fine):
        graph = g._build().tocoo()
        assert sorted(zip(graph.row.tolist(), graph.col.tolist(), graph.data.tolist(),
                          strict=True)) == _reference_graph(g)
    assert walled._build().nnz < fine._build().nnz


def _plain_path(g: Grid, start: tuple[float, float], goal: tuple[float, float]
                ) -> list[tuple[float, float]]:
    """`Grid.path` as a walk over the arrays themselves, a look-up per neighbour."""
    field_ = g.distance_field(goal)
    cur, goal_c, free = g.cell(start), g.cell(goal), ~g.blocked
    out = [g.point(cur)]
    while cur != goal_c:
        best, best_v = cur, math.inf
        for dx, dy, cost in _STEPS:
            nxt = (cur[0] + dx, cur[1] + dy)
            if not (0 <= nxt[0] < g.nx and 0 <= nxt[1] < g.ny) or not free[nxt]:
                continue
            if dx and dy and not (free[cur[0] + dx, cur[1]] and free[cur[0], cur[1] + dy]):
                continue
            v = field_[nxt] + cost * g.spec.resolution
            if v < best_v:
                best, best_v = nxt, v
        cur = best
        out.append(g.point(cur))
    return out


def _plain_still_open(old: Grid, new: Grid, field_: np.ndarray[Any, Any],
                      start: tuple[int, int], goal: tuple[int, int]) -> bool:
    """`path_still_open` as a walk over the arrays themselves."""
    res, ob, nb, cur = old.spec.resolution, old.blocked, new.blocked, start
    if nb[cur]:
        return False
    while cur != goal:
        i, j = cur
        for dx, dy, cost in _STEPS:
            a, b = i + dx, j + dy
            if not (0 <= a < old.nx and 0 <= b < old.ny) or ob[a, b] or (
                    dx and dy and (ob[a, j] or ob[i, b])):
                continue
            if field_[a, b] + cost * res == field_[cur]:
                break
        else:
            return False
        if nb[a, b] or (dx and dy and (nb[a, j] or nb[i, b])):
            return False
        cur = (a, b)
    return True


@pytest.mark.parametrize("seed", range(4))
def test_paths_and_open_paths_walk_as_the_plain_walks(seed: int) -> None:
    """Random maps (half-inch and 2-inch lattices too), the paths to a few goals from many
    starts, and whether each is still open on a grid blocking more:
    the windowed walks give the very points and answers of walks over the arrays."""
    rng = np.random.default_rng(300 + seed)
    res = float(rng.choice([0.5, 1.0, 2.0]))
    spec = MapSpec(bounds=((0.0, 0.0), (24.0 * res, 18.0 * res)), resolution=res)
    boxes = [Box(min=(float(x), float(y)), max=(float(x + w), float(y + h)))
             for x, y, w, h in rng.uniform(0, 14 * res, (14, 4))]
    old, new = Grid(spec), Grid(spec)
    old.add_obstacles(boxes[:10])
    new.add_obstacles(boxes)        # four more: some shortest paths cut
    free = list(zip(*np.nonzero(~old.blocked), strict=True))
    opened = shut = 0
    for g_i in rng.choice(len(free), 4, replace=False):
        goal_c = (int(free[g_i][0]), int(free[g_i][1]))
        goal = old.point(goal_c)
        field_ = old.distance_field(goal)
        for s_i in rng.choice(len(free), 60, replace=False):
            start_c = (int(free[s_i][0]), int(free[s_i][1]))
            if not math.isfinite(field_[start_c]):
                continue
            assert old.path(old.point(start_c), goal) == _plain_path(old, old.point(start_c),
                                                                    goal)
            want = _plain_still_open(old, new, field_, start_c, goal_c)
            assert path_still_open(old, new, field_, start_c, goal_c) is want
            opened += want
            shut += not want
    assert opened > 10 and shut > 10
