"""The world's fast paths against the plain computations they stand for, to the bit.

The fingerprint's missions reach the common cases; these tests drive the rest (random maps,
obstacles that appear, walls too wide for the bucket index, long segments, scans repeated from
one pose) and compare with the straightforward loop the fast path replaced.
"""

from __future__ import annotations

import math
import random
from typing import Any

from bnmrta.core.domain import Box, Mission
from bnmrta.world.geometry import contains, segment_hits_box, sensed_part
from bnmrta.world.sim import Obstacle, World

from .conftest import Loop


def _mission(rng: random.Random, n_obstacles: int, wide: bool) -> Mission:
    """Two robots with sensors on a 60 x 60 map of random boxes (a quarter on the lattice,
    unknown ones among them, one huge wall when `wide`)."""
    boxes: list[dict[str, Any]] = []
    for k in range(n_obstacles):
        x0, y0 = rng.uniform(-28, 26), rng.uniform(-28, 26)
        w, h = rng.uniform(0.3, 9.0), rng.uniform(0.3, 9.0)
        if k % 4 == 0:
            x0, y0, w, h = round(x0), round(y0), max(round(w), 1), max(round(h), 1)
        boxes.append({"min": [x0, y0], "max": [x0 + w, y0 + h], "known": rng.random() < 0.5})
    if wide:
        boxes.append({"min": [-5000.0, 29.0], "max": [5000.0, 29.5]})
    return Mission.model_validate({
        "robots": [{"id": r, "skills": ["driving", "sensor"], "battery": 3.3,
                    "position": [0, 0], "speed": 2.0, "sensor_range": reach}
                   for r, reach in (("A", 4.0), ("B", 6.0))],
        "tasks": [{"id": "T1", "skills": ["driving"], "target": [1, 1]}],
        "map": {"bounds": [[-30, -30], [30, 30]], "obstacles": boxes},
    })


def _first_blocking(w: World, a: tuple[float, float], b: tuple[float, float]
                    ) -> Obstacle | None:
    """`World._blocking` as a plain loop over every active obstacle, in order."""
    for ob in w.obstacles:
        if ob.active and not contains(ob.box, a) and segment_hits_box(a, b, ob.box):
            return ob
    return None


def _point(rng: random.Random, snap: bool) -> tuple[float, float]:
    x, y = rng.uniform(-30, 30), rng.uniform(-30, 30)
    return (round(x * 2) / 2, round(y * 2) / 2) if snap else (x, y)


def test_blocking_finds_the_first_obstacle_the_plain_loop_finds(loop: Loop) -> None:
    """40 random maps (a third with a wall too wide for the bucket index), 600 segments each
    (steps of up to 1.5 inches, a tenth of them long, a third on the half-inch lattice so that
    edges are met), with obstacles appearing part-way: the same obstacle as the plain loop
    every time. About a tenth of the segments are blocked, so both answers are exercised."""
    rng = random.Random(5)
    blocked = total = 0
    for n in range(40):
        w = World(_mission(rng, rng.randint(0, 30), wide=n % 3 == 0), loop)
        for k in range(600):
            if k in (200, 400):
                x0, y0 = rng.uniform(-28, 26), rng.uniform(-28, 26)
                w.add_obstacle(Box(min=(x0, y0), max=(x0 + rng.uniform(0.5, 6),
                                                      y0 + rng.uniform(0.5, 6))))
            snap = k % 3 == 0
            a = _point(rng, snap)
            if k % 10 == 0:
                b = _point(rng, snap)
            else:
                b = (a[0] + rng.uniform(-1.5, 1.5), a[1] + rng.uniform(-1.5, 1.5))
                if snap:
                    b = (round(b[0] * 2) / 2, round(b[1] * 2) / 2)
            want = _first_blocking(w, a, b)
            assert w._blocking(a, b) is want
            blocked += want is not None
            total += 1
    assert 0.03 * total < blocked < 0.5 * total


def _fresh_scan(w: World, robot: str) -> list[Box]:
    """A scan with the world's scan memory forgotten: what it computes from scratch."""
    w._last_scan.clear()
    w._parts.clear()
    w._marked.clear()
    return w.scan(robot)


def test_a_scan_sees_what_a_scan_from_scratch_sees(loop: Loop) -> None:
    """30 random maps, two robots taking 300 scans each on a half-inch lattice, staying put a
    third of the time and sometimes seeing obstacles appear, one sensor failing a fifth of its
    uses (its random draws in the same order): the remembering world and one
    that forgets before every scan return equal parts and log the same events, and the
    robots' maps end up the same, lattice point for lattice point."""
    rng = random.Random(9)
    repeats = parts = 0
    for _ in range(30):
        m = _mission(rng, rng.randint(3, 30), wide=False)
        fast, slow = World(m, loop), World(m, loop)
        for w in (fast, slow):      # A's sensor fails now and then: its draws come first
            w.degrade_skill("A", "sensor", 0.8)
        for k in range(300):
            rid = "AB"[k % 2]
            if k % 75 == 74:
                x0, y0 = rng.uniform(-28, 26), rng.uniform(-28, 26)
                box = Box(min=(x0, y0), max=(x0 + 3.0, y0 + 2.0))
                fast.add_obstacle(box)
                slow.add_obstacle(box)
            if rng.random() < 2 / 3:
                p = (round(rng.uniform(-29, 29) * 2) / 2, round(rng.uniform(-29, 29) * 2) / 2)
                fast.robots[rid].position = slow.robots[rid].position = p
            else:
                repeats += 1
            failed = slow.robots[rid].faults.get("sensor", 0)
            got, want = fast.scan(rid), _fresh_scan(slow, rid)
            assert got == want
            reach = m.robot(rid).sensor_range
            if slow.robots[rid].faults.get("sensor", 0) == failed:     # the sensor worked
                assert want == [q for ob in slow.obstacles if ob.active if (
                    q := sensed_part(slow.robots[rid].position, ob.box, reach))]
            parts += len(want)
        assert [e.as_dict() for e in fast.events] == [e.as_dict() for e in slow.events]
        assert fast._map_version == slow._map_version
        assert set(fast._maps) == set(slow._maps)
        for rid in fast._maps:
            assert (fast._maps[rid].blocked == slow._robot_map(rid).blocked).all()
    assert repeats > 2000 and parts > 2000
    assert any(e.kind == "skill_malfunction" for e in fast.events)


def _signs(b: Box) -> list[float]:
    return [math.copysign(1.0, c) for c in (*b.min, *b.max)]


def test_parts_with_a_zero_keep_their_signs_and_are_kept(loop: Loop) -> None:
    """Boxes alike but for the sign of a zero corner (0.0 and -0.0 are one key of a dict but
    print apart): each scan's parts carry the signs the plain clipping gives, and a scan from
    another pose that sees the same parts returns the parts kept."""
    corners = [((0.0, 1.0), (2.0, 3.0)), ((-0.0, 1.0), (2.0, 3.0)),
               ((3.0, -0.0), (4.0, 2.0)), ((3.0, 0.0), (4.0, 2.0))]
    m = Mission.model_validate({
        "robots": [{"id": "A", "skills": ["driving", "sensor"], "battery": 3.3,
                    "position": [1.0, 2.0], "sensor_range": 6.0}],
        "tasks": [{"id": "T1", "skills": ["driving"], "target": [8, 8]}],
        "map": {"bounds": [[-10, -10], [10, 10]],
                "obstacles": [{"min": list(lo), "max": list(hi), "known": False}
                              for lo, hi in corners]}})
    w = World(m, loop)
    assert [_signs(ob.box) for ob in w.obstacles] == [
        [math.copysign(1.0, c) for c in (*lo, *hi)] for lo, hi in corners]
    first = w.scan("A")
    want = [sensed_part((1.0, 2.0), ob.box, 6.0) for ob in w.obstacles]
    assert first == want and [_signs(b) for b in first] == [_signs(b) for b in want if b]
    w.robots["A"].position = (1.5, 2.0)     # another pose: scanned again, the same parts
    second = w.scan("A")
    assert all(a is b for a, b in zip(first, second, strict=True))
    logged = [e.data["part"] for e in w.events if e.kind == "obstacle_sensed"]
    assert [[math.copysign(1.0, c) for c in (*lo, *hi)] for lo, hi in logged] == \
        [_signs(b) for b in first]
