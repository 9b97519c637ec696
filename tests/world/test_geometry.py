"""Geometry of the simulated world: what a range sensor reports."""

from __future__ import annotations

import random

from bnmrta.core.domain import Box
from bnmrta.world.geometry import distance_to_box, sensed_part


def test_a_sensed_part_is_the_part_of_the_box_within_reach() -> None:
    """Over 2000 random scenes (280 of them seen): the part lies in the box and within the
    square of the reach, the box was within reach, and it is a box of floats (not `known`)."""
    rng = random.Random(7)
    seen = 0
    for _ in range(2000):
        x0, y0 = rng.uniform(-50, 50), rng.uniform(-50, 50)
        box = Box(min=(x0, y0), max=(x0 + rng.uniform(0.1, 30), y0 + rng.uniform(0.1, 30)))
        p = (rng.uniform(-60, 60), rng.uniform(-60, 60))
        reach = rng.choice([5.0, 12.0, 30.0])
        part = sensed_part(p, box, reach)
        if part is None:
            continue
        seen += 1
        assert not part.known
        assert all(type(v) is float for v in (*part.min, *part.max))
        assert distance_to_box(p, box) <= reach
        assert box.min[0] <= part.min[0] < part.max[0] <= box.max[0]
        assert box.min[1] <= part.min[1] < part.max[1] <= box.max[1]
        for lo, hi, c in ((part.min[0], part.max[0], p[0]), (part.min[1], part.max[1], p[1])):
            assert c - reach <= lo and hi <= c + reach
    assert seen > 200
