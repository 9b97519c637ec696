"""The 8-connected grid planner: octile distances, obstacles, no corner cutting, paths."""

from __future__ import annotations

import itertools
import math

import pytest

from bnmrta.core.domain import Box, MapSpec
from bnmrta.world.grid import Grid, PlanningError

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
