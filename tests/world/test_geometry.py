"""Geometry of the simulated world: what a range sensor reports."""

from __future__ import annotations

import math
import random

from bnmrta.core.domain import Box
from bnmrta.world.geometry import distance_to_box, sensed_bounds, sensed_box, sensed_part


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


def _sensed_part_by_distance(p: tuple[float, float], box: Box, reach: float) -> Box | None:
    """`sensed_part` as it was written before `sensed_bounds`: `distance_to_box`, then the
    box clipped to the reach square, as a validated Box."""
    if distance_to_box(p, box) > reach:
        return None
    lo = (max(box.min[0], p[0] - reach), max(box.min[1], p[1] - reach))
    hi = (min(box.max[0], p[0] + reach), min(box.max[1], p[1] + reach))
    if hi[0] - lo[0] <= 1e-9 or hi[1] - lo[1] <= 1e-9:
        return None
    return Box(min=lo, max=hi, known=False)


def test_sensed_bounds_give_the_very_floats_of_the_box_clipping() -> None:
    """Over 20000 random scenes (about 1800 seen, 8 grazed: within reach, no area), a quarter
    of them on a half-inch lattice so that edges, corners and exact reach are met, where floats
    disagree if anything does: the same parts, to the bit and the sign, as the
    distance-then-clip formula, and None exactly where it gives None."""
    rng = random.Random(11)
    seen = grazed = 0
    for n in range(20000):
        snap = n % 4 == 0
        def v(lo: float, hi: float, snap: bool = snap) -> float:
            x = rng.uniform(lo, hi)
            return round(x * 2) / 2 if snap else x
        x0, y0 = v(-50, 50), v(-50, 50)
        box = Box(min=(x0, y0), max=(x0 + max(v(0, 30), 0.5), y0 + max(v(0, 30), 0.5)))
        p = (v(-60, 60), v(-60, 60))
        reach = rng.choice([0.5, 4.0, 6.0, 12.0, 30.0])
        want = _sensed_part_by_distance(p, box, reach)
        got = sensed_bounds(p[0], p[1], reach, *box.min, *box.max)
        assert sensed_part(p, box, reach) == want
        if want is None:
            assert got is None
            grazed += distance_to_box(p, box) <= reach
            continue
        seen += 1
        assert got == (want.min, want.max)
        assert [math.copysign(1.0, c) for c in (*got[0], *got[1])] == \
            [math.copysign(1.0, c) for c in (*want.min, *want.max)]
    assert seen > 1500 and grazed > 0


def _same_model(a: Box, b: Box) -> bool:
    """Two boxes alike in everything pydantic keeps and shows, signs of zeros included."""
    return (a == b and a.__dict__ == b.__dict__ and repr(a) == repr(b) and hash(a) == hash(b)
            and a.model_fields_set == b.model_fields_set and a.model_dump() == b.model_dump()
            and a.model_dump_json() == b.model_dump_json()
            and a.__pydantic_extra__ == b.__pydantic_extra__
            and a.__pydantic_private__ == b.__pydantic_private__
            and a.model_copy(update={"known": True}) == b.model_copy(update={"known": True}))


def test_a_sensed_box_is_the_validated_box_field_for_field() -> None:
    """`sensed_box` skips validation: over random corners (zeros of either sign among them)
    it is the model `Box(min=..., max=..., known=False)` validates, in every respect."""
    rng = random.Random(5)
    for _ in range(2000):
        x0, y0 = rng.choice([0.0, -0.0, rng.uniform(-500, 500)]), rng.uniform(-500, 500)
        lo = (x0, y0)
        hi = (x0 + rng.uniform(1e-6, 80), rng.choice([0.0, -0.0]) if y0 < 0 else
              y0 + rng.uniform(1e-6, 80))
        want = Box(min=lo, max=hi, known=False)
        got = sensed_box(lo, hi)
        assert _same_model(got, want)
        assert [math.copysign(1.0, c) for c in (*got.min, *got.max)] == \
            [math.copysign(1.0, c) for c in (*want.min, *want.max)]
    # each box its own fields-set: one box's is not another's
    a, b = sensed_box((0.5, 0.5), (1.5, 1.5)), sensed_box((2.0, 2.0), (3.0, 3.0))
    assert a.model_fields_set is not b.model_fields_set
