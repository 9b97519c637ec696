"""Plane geometry the simulated world needs: segments against boxes, and what a range sensor sees.

Obstacles are closed axis-aligned boxes (`bnmrta.core.domain.Box`), the same sets the grid planner
blocks (it blocks the lattice points on a box's boundary too), so a robot that follows a planned
path never touches one, and a step that does touch one is a collision.
"""

from __future__ import annotations

import itertools
import math

from bnmrta.core.domain import Box, Point

EPS = 1e-9


def contains(box: Box, p: Point, margin: float = 0.0) -> bool:
    """True when `p` lies in the closed box grown by `margin` on every side."""
    return (box.min[0] - margin <= p[0] <= box.max[0] + margin
            and box.min[1] - margin <= p[1] <= box.max[1] + margin)


def segment_hits_box(a: Point, b: Point, box: Box) -> bool:
    """Whether the closed segment a-b meets the closed box (Liang-Barsky clipping)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    # a segment whose bounding box is clear of the box by more than the clipping's tolerance
    # misses it (the common case: one short step against every obstacle of the map)
    slack = 1e-6 * (1.0 + abs(dx) + abs(dy))
    if (max(a[0], b[0]) < box.min[0] - slack or min(a[0], b[0]) > box.max[0] + slack
            or max(a[1], b[1]) < box.min[1] - slack or min(a[1], b[1]) > box.max[1] + slack):
        return False
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, a[0] - box.min[0]), (dx, box.max[0] - a[0]),
                 (-dy, a[1] - box.min[1]), (dy, box.max[1] - a[1])):
        if abs(p) < EPS:
            if q < -EPS:
                return False
            continue
        r = q / p
        if p < 0:
            t0 = max(t0, r)
        else:
            t1 = min(t1, r)
        if t0 > t1 + EPS:
            return False
    return True


def distance_to_box(p: Point, box: Box) -> float:
    """Euclidean distance from `p` to the nearest point of the box (0 inside)."""
    dx = max(box.min[0] - p[0], 0.0, p[0] - box.max[0])
    dy = max(box.min[1] - p[1], 0.0, p[1] - box.max[1])
    return math.hypot(dx, dy)


def sensed_part(p: Point, box: Box, reach: float) -> Box | None:
    """The part of `box` a range sensor at `p` with range `reach` reports, or None.

    A box is seen when its nearest point is within `reach`; the report is the box clipped to the
    square of half-side `reach` around `p`, so a robot learns the end of a long wall it looks at,
    not the whole wall. Occlusion is not modelled (the IR sensor of Sec. 9.2.1 is short-ranged).
    """
    part = sensed_bounds(p[0], p[1], reach, box.min[0], box.min[1], box.max[0], box.max[1])
    return None if part is None else Box(min=part[0], max=part[1], known=False)


#: what validating `Box(min=..., max=..., known=False)` records as set (`sensed_box`)
_SENSED_FIELDS = frozenset({"min", "max", "known"})
_new, _set = object.__new__, object.__setattr__


def sensed_box(lo: Point, hi: Point) -> Box:
    """`Box(min=lo, max=hi, known=False)` for corners `sensed_bounds` gave from plain floats
    (a validated box's, a robot's pose and range in the world), without validating them
    again: they are floats within the validated box, lo below hi (what validation checks), so
    the model is the one validation makes, field for field (tests/world/test_geometry.py
    compares the two). Not for corners of any other kind: validation would turn an int or a
    numpy float into a float. Why: a scan makes one for every new part it sees, and pydantic's
    validation costs twice this (its `model_construct` more still)."""
    box: Box = _new(Box)
    _set(box, "__dict__", {"min": lo, "max": hi, "known": False, "appears_at": 0.0})
    _set(box, "__pydantic_fields_set__", set(_SENSED_FIELDS))
    _set(box, "__pydantic_extra__", None)
    _set(box, "__pydantic_private__", None)
    return box


def sensed_bounds(x: float, y: float, reach: float, x0: float, y0: float, x1: float,
                  y1: float) -> tuple[Point, Point] | None:
    """`sensed_part` in plain numbers: the corners of the part of the box (x0, y0)-(x1, y1) a
    sensor at (x, y) reports, or None (what the world's scan calls once per obstacle, without
    building a `Box` it may not need).

    >>> sensed_bounds(0.0, 0.0, 5.0, 2.0, -1.0, 9.0, 1.0)
    ((2.0, -1.0), (5.0, 1.0))
    >>> sensed_bounds(0.0, 0.0, 5.0, 6.0, -1.0, 9.0, 1.0) is None
    True
    """
    # `distance_to_box`: the same gaps (the larger of the two sides', else 0; a zero's sign,
    # the only thing `max` might pick differently, does not change `hypot`), without a
    # three-argument `max`, which even the compiled build calls as a Python builtin
    gx, gy = x0 - x, y0 - y
    if x - x1 > gx:
        gx = x - x1
    if y - y1 > gy:
        gy = y - y1
    if math.hypot(gx if gx > 0.0 else 0.0, gy if gy > 0.0 else 0.0) > reach:
        return None
    lo = (max(x0, x - reach), max(y0, y - reach))
    hi = (min(x1, x + reach), min(y1, y + reach))
    if hi[0] - lo[0] <= EPS or hi[1] - lo[1] <= EPS:
        return None  # the sensor grazes an edge or corner: nothing with an area to report
    return lo, hi


def polyline_length(points: list[Point]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(points))
