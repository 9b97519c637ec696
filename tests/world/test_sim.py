"""The simulated world: motion, sensing, detection, carrying, faults and determinism."""

from __future__ import annotations

import itertools
import math
from typing import Any

import pytest

from bnmrta.core.domain import Box, Mission
from bnmrta.world.geometry import contains
from bnmrta.world.grid import Grid
from bnmrta.world.hardware import Hardware
from bnmrta.world.sim import FAILED_CONDITION, World
from bnmrta.world.travel import GridCache

from .conftest import Loop

SQRT2 = math.sqrt(2.0)


def mission(**over: Any) -> Mission:
    """Two robots on an open 40 x 40 map; `over` replaces top-level fields."""
    doc: dict[str, Any] = {
        "robots": [
            {"id": "C", "skills": ["driving", "camera", "sensor"], "battery": 3.3,
             "position": [0, 0], "speed": 2.0, "sensor_range": 4.0},
            {"id": "A", "skills": ["driving", "arm", "sensor"], "battery": 3.2,
             "position": [5, 0], "speed": 2.0},
        ],
        "tasks": [
            {"id": "T1", "skills": ["driving", "camera"], "target": [10, 0]},
            {"id": "T2", "skills": ["driving", "arm"], "target": [5, 0], "deliver_to": [10, 5]},
            {"id": "T3", "skills": ["driving", "camera"], "target": [0, 10],
             "target_present": False},
        ],
        "map": {"bounds": [[-20, -20], [20, 20]]},
        "world": {"tick": 0.25, "detect_time": 3.0, "detect_probability": 1.0},
    }
    doc.update(over)
    return Mission.model_validate(doc)


class Recorder:
    """An on_done callback that remembers (time, result)."""

    def __init__(self, loop: Loop) -> None:
        self.loop = loop
        self.calls: list[tuple[float, bool]] = []

    def __call__(self, ok: bool) -> None:
        self.calls.append((self.loop.now(), ok))


def test_hardware_satisfies_the_protocol(loop: Loop) -> None:
    w = World(mission(), loop)
    assert isinstance(w.hardware("C"), Hardware)
    assert w.hardware("C") is w.hardware("C")
    with pytest.raises(KeyError):
        w.hardware("nobody")


def test_drive_takes_octile_length_over_speed(loop: Loop) -> None:
    m = mission()
    w = World(m, loop)
    path = Grid(m.map).path((0, 0), (6, 3))       # 3 straight + 3 diagonal steps
    hw, done = w.hardware("C"), Recorder(loop)
    hw.drive(path, done)
    assert done.calls == []                        # never called from inside drive()
    loop.run()
    length = 3 + 3 * SQRT2
    assert done.calls == [(pytest.approx(length / 2.0, abs=1e-9), True)]
    assert hw.pose() == (6.0, 3.0)
    assert hw.battery() == pytest.approx(3.3 - 0.0005 * length)
    samples = [p for p in w.trajectory if p.robot == "C"]
    assert samples[0].t == 0.0 and (samples[0].x, samples[0].y) == (0.0, 0.0)
    assert len(samples) == 1 + math.ceil(length / 2.0 / 0.25)   # one per tick, last partial
    gaps = [b.t - a.t for a, b in itertools.pairwise(samples)]
    assert all(g == pytest.approx(0.25) for g in gaps[:-1]) and 0 < gaps[-1] <= 0.25


def test_unsensed_obstacle_blocks_and_range_scan_sees_it(loop: Loop) -> None:
    wall = Box(min=(8, -3), max=(9, 3), known=False)
    w = World(mission(map={"bounds": [[-20, -20], [20, 20]], "obstacles": [wall]}), loop)
    hw, done = w.hardware("C"), Recorder(loop)
    assert hw.range_scan() == []                   # 8 inches away, range 4
    hw.drive([(12, 0)], done)                      # straight through the unknown wall
    loop.run()
    assert done.calls == [(pytest.approx(3.5), False)]
    assert hw.pose() == (7.0, 0.0)                 # stopped one 1-inch step short of it
    assert [e.kind for e in w.events] == ["blocked"]
    seen = hw.range_scan()
    assert seen == [Box(min=(8, -3), max=(9, 3), known=False)]
    hw.range_scan()
    assert [e.kind for e in w.events].count("obstacle_sensed") == 1   # logged once per robot
    # a wall longer than the range is reported only as far as the sensor reaches
    long_wall = Box(min=(-10, 3), max=(10, 4))
    w2 = World(mission(map={"bounds": [[-20, -20], [20, 20]], "obstacles": [long_wall]}), loop)
    assert w2.hardware("C").range_scan() == [Box(min=(-4, 3), max=(4, 4), known=False)]
    assert not any(e.kind == "obstacle_sensed" for e in w2.events)   # known: not news


@pytest.mark.parametrize("tick", [0.25, 0.3, 0.7])
def test_a_blocked_robot_stops_on_a_cell_it_can_plan_from(loop: Loop, tick: float) -> None:
    """Whatever the tick, the robot stops on a waypoint (a lattice point outside the box), so
    once it knows the box its own planner can still route from where it stands."""
    hidden = Box(min=(5.5, 3.5), max=(12, 6), known=False)
    m = mission(map={"bounds": [[-20, -20], [20, 20]], "obstacles": [hidden]},
                world={"tick": tick})
    w = World(m, loop)
    done = Recorder(loop)
    w.hardware("C").drive(Grid(m.map).path((0, 0), (10, 10)), done)   # diagonal into the box
    loop.run()
    assert done.calls[0][1] is False
    x, y = w.pose("C")
    assert (x, y) == (5.0, 5.0) and not contains(hidden, (x, y))
    knows = Grid(m.map)
    knows.add_obstacles([hidden])
    assert knows.is_free((x, y)) and math.isfinite(knows.distance((x, y), (10, 10)))


def test_planned_route_around_a_known_obstacle_is_not_blocked(loop: Loop) -> None:
    wall = Box(min=(4, -4), max=(5, 4))
    m = mission(map={"bounds": [[-20, -20], [20, 20]], "obstacles": [wall]})
    w = World(m, loop)
    done = Recorder(loop)
    path = Grid(m.map).path((0, 0), (10, 0))
    w.hardware("C").drive(path, done)
    loop.run()
    assert done.calls[-1][1] is True and w.pose("C") == (10.0, 0.0)


def test_detection_takes_detect_time_and_is_never_found_where_absent(loop: Loop) -> None:
    w = World(mission(), loop)
    hw = w.hardware("C")
    w.robots["C"].position = (10.0, 0.0)
    found = Recorder(loop)
    hw.detect_target((10, 0), found)
    loop.run()
    assert found.calls == [(3.0, True)]
    w.robots["C"].position = (0.0, 10.0)
    absent = Recorder(loop)
    for _ in range(20):
        hw.detect_target((0, 10), absent)
    loop.run()
    assert [ok for _, ok in absent.calls] == [False] * 20
    far = Recorder(loop)
    hw.detect_target((10, 0), far)                 # 14 inches from the target
    loop.run()
    assert far.calls[0][1] is False
    no_camera = Recorder(loop)
    w.hardware("A").detect_target((5, 0), no_camera)
    loop.run()
    assert no_camera.calls[0][1] is False


def test_detection_probability_is_seeded(loop: Loop) -> None:
    def run(seed: int) -> list[bool]:
        lp = Loop()
        w = World(mission(world={"detect_probability": 0.7, "detect_time": 3.0}), lp, seed)
        w.robots["C"].position = (10.0, 0.0)
        out: list[bool] = []
        for _ in range(2000):
            w.hardware("C").detect_target((10, 0), out.append)
        lp.run()
        return out

    a = run(7)
    assert a == run(7)
    assert a != run(8)
    rate = sum(a) / len(a)
    assert abs(rate - 0.7) < 4 * math.sqrt(0.7 * 0.3 / len(a))   # 4 sigma: 0.659..0.741


def test_move_target_carries_it_to_dst(loop: Loop) -> None:
    w = World(mission(), loop)
    hw, done = w.hardware("A"), Recorder(loop)
    assert set(w.target_positions()) == {"T1", "T2"}          # T3's point has no target
    hw.move_target((5, 0), (10, 5), done, waypoints=[(10, 5)])
    loop.run(until=1.0)
    assert hw.carrying() == "T2"
    assert w.target_positions()["T2"] == hw.pose() != (5.0, 0.0)   # it moves with the robot
    loop.run()
    assert done.calls == [(pytest.approx(5 * SQRT2 / 2), True)]
    assert w.target_positions()["T2"] == (10.0, 5.0) and hw.carrying() is None
    assert [e.kind for e in w.events] == ["target_picked", "target_moved"]
    again = Recorder(loop)
    hw.move_target((5, 0), (0, 0), again)          # the robot is no longer at src
    w.hardware("C").move_target((10, 0), (0, 0), again)   # no arm
    loop.run()
    assert [ok for _, ok in again.calls] == [False, False]
    assert [e.data["reason"] for e in w.events if e.kind == "refused"] == ["not at src",
                                                                            "no arm skill"]


def test_carrying_without_waypoints_senses_and_routes_around(loop: Loop) -> None:
    hidden = Box(min=(7, 1), max=(8, 9), known=False)   # across the straight line to (10, 5)
    w = World(mission(map={"bounds": [[-20, -20], [20, 20]], "obstacles": [hidden]}), loop)
    done = Recorder(loop)
    w.hardware("A").move_target((5, 0), (10, 5), done)
    loop.run()
    assert done.calls[-1][1] is True
    assert w.target_positions()["T2"] == (10.0, 5.0)
    kinds = [e.kind for e in w.events]
    assert "obstacle_sensed" in kinds and "blocked" not in kinds


def test_the_body_routes_on_the_team_cache_s_grid_of_the_same_cells(loop: Loop) -> None:
    """A world given the team's grid cache routes on the cache's grid that blocks the same
    lattice points as the robot's own map (its fields searched once for both), and on its
    own map while the cache has no such grid: the same paths either way."""
    hidden = Box(min=(7, 1), max=(8, 9), known=False)
    m = mission(map={"bounds": [[-20, -20], [20, 20]], "obstacles": [hidden]})
    grids = GridCache(m)
    w = World(m, loop, grids=grids)
    base = grids.grid_of([])
    assert w._route_map("A") is base and w._robot_map("A") is not base
    done = Recorder(loop)
    w.hardware("A").move_target((5, 0), (10, 5), done)
    loop.run()
    assert done.calls[-1][1] is True and w.target_positions()["T2"] == (10.0, 5.0)
    own = w._robot_map("A")
    assert bool(own.blocked.any()) and w._route_map("A") is own    # no such grid cached
    parts = [Box(min=lo, max=hi, known=False) for lo, hi in sorted(w._marked["A"])]
    team = grids.grid_of(parts)                     # the agents' grid of what A sensed
    assert w._route_map("A") is team and team is not own
    p, q = (10.0, 5.0), (-5.0, 3.0)
    assert team.path(p, q) == own.path(p, q)
    alone = World(m, Loop())                        # no cache: its own map, always
    assert alone._route_map("A") is alone._robot_map("A")


def test_robot_failure_ends_the_drive_and_reports_table_6_9(loop: Loop) -> None:
    m = mission(faults=[{"at": 1.0, "kind": "robot_failure", "robot": "C"}])
    w = World(m, loop)
    hw, done = w.hardware("C"), Recorder(loop)
    assert w.condition_of("C", "driving") is None
    hw.drive([(20, 0)], done)
    loop.run()
    assert done.calls == [(1.0, False)]
    assert not hw.alive() and hw.pose() == (2.0, 0.0)
    assert hw.skill_condition("driving") == FAILED_CONDITION == 0.001
    assert w.robot_view("C").failed and w.robot_view("C").position == (2.0, 0.0)
    assert [e.kind for e in w.fault_log()] == ["robot_failure"]
    later = Recorder(loop)
    hw.drive([(0, 0)], later)
    hw.detect_target((2, 0), later)
    loop.run()
    assert [ok for _, ok in later.calls] == [False, False] and hw.range_scan() == []


def test_failure_during_detection_and_carrying(loop: Loop) -> None:
    m = mission(faults=[{"at": 1.0, "kind": "robot_failure", "robot": "C"},
                        {"at": 1.0, "kind": "robot_failure", "robot": "A"}])
    w = World(m, loop)
    w.robots["C"].position = (10.0, 0.0)
    seen, moved = Recorder(loop), Recorder(loop)
    w.hardware("C").detect_target((10, 0), seen)
    w.hardware("A").move_target((5, 0), (15, 0), moved, waypoints=[(15, 0)])
    loop.run()
    assert seen.calls == [(1.0, False)] and moved.calls == [(1.0, False)]
    assert w.target_positions()["T2"] == (7.0, 0.0)            # dropped where A died
    assert "target_dropped" in [e.kind for e in w.events]


def test_skill_degradation_sets_the_condition_and_the_skill_fails(loop: Loop) -> None:
    m = mission(faults=[{"at": 0.5, "kind": "skill_degradation", "robot": "C",
                         "skill": "camera", "condition": 0.0}])
    w = World(m, loop)
    w.robots["C"].position = (10.0, 0.0)
    out = Recorder(loop)
    loop.run()
    assert w.condition_of("C", "camera") == 0.0
    assert w.robot_view("C").skill_condition == {"camera": 0.0}
    for _ in range(5):
        w.hardware("C").detect_target((10, 0), out)
    loop.run()
    assert [ok for _, ok in out.calls] == [False] * 5
    assert [e.data["reason"] for e in w.events if e.kind == "target_not_found"] == [
        "camera malfunction"] * 5


def test_obstacle_fault_and_late_map_obstacle_appear_on_time(loop: Loop) -> None:
    late = Box(min=(3, -2), max=(4, 2), known=False, appears_at=2.0)
    m = mission(map={"bounds": [[-20, -20], [20, 20]], "obstacles": [late]},
                faults=[{"at": 1.0, "kind": "obstacle",
                         "obstacle": {"min": [-4, -2], "max": [-3, 2]}}])
    w = World(m, loop)
    assert w.active_obstacles() == []
    loop.run(until=1.5)
    assert len(w.active_obstacles()) == 1
    east, west = Recorder(loop), Recorder(loop)
    w.hardware("C").drive([(10, 0)], east)        # the box at x=3 appears at 2 s, ahead
    loop.run()
    assert east.calls == [(2.5, False)]            # the step from x=2 onto x=3 is refused
    assert w.pose("C") == (2.0, 0.0)
    assert [e.kind for e in w.events] == ["obstacle_appeared", "obstacle_appeared", "blocked"]
    w.robots["C"].position = (0.0, 0.0)
    w.hardware("C").drive([(-10, 0)], west)
    loop.run()
    assert west.calls[0][1] is False and w.pose("C")[0] > -3.0


def test_stop_and_preemption_end_the_pending_drive(loop: Loop) -> None:
    w = World(mission(), loop)
    hw = w.hardware("C")
    first, second = Recorder(loop), Recorder(loop)
    hw.drive([(10, 10)], first)
    loop.run(until=1.0)
    hw.drive([(0, -10)], second)                   # preempts the first
    loop.run(until=2.0)
    hw.stop()
    loop.run()
    assert first.calls == [(1.0, False)] and second.calls == [(2.0, False)]


def test_battery_below_two_volts_fails_the_robot(loop: Loop) -> None:
    doc = mission().model_dump()
    doc["robots"][0]["battery"] = 2.01
    doc["robots"][0]["battery_drain"] = 0.01       # volts per inch driven
    w = World(Mission.model_validate(doc), loop)
    done = Recorder(loop)
    w.hardware("C").drive([(20, 0)], done)
    loop.run()
    assert done.calls[0][1] is False and not w.alive("C")
    assert w.events[0].data["reason"] == "battery" and w.pose("C")[0] == pytest.approx(1.5)


def scenario(seed: int) -> tuple[list[Any], list[Any]]:
    """A run with random detections, a hidden obstacle, a degradation and a failure."""
    lp = Loop()
    m = mission(
        map={"bounds": [[-20, -20], [20, 20]],
             "obstacles": [{"min": [7, 1], "max": [8, 9], "known": False}]},
        world={"detect_probability": 0.5, "tick": 0.1},
        faults=[{"at": 2.0, "kind": "skill_degradation", "robot": "C", "skill": "driving",
                 "condition": 0.5},
                {"at": 9.0, "kind": "robot_failure", "robot": "C"}])
    w = World(m, lp, seed)
    c, a = w.hardware("C"), w.hardware("A")

    def look(_: bool = True) -> None:
        if c.alive():
            c.detect_target((10, 0), lambda ok: c.drive([(10, 0), (0, 5), (10, 0)], look))

    c.drive([(10, 0)], look)
    a.move_target((5, 0), (10, 5), lambda ok: None)
    lp.run(until=60.0)
    return [p._asdict() for p in w.trajectory], [e.as_dict() for e in w.events]


def test_a_seed_determines_the_run() -> None:
    t1, e1 = scenario(3)
    t2, e2 = scenario(3)
    assert t1 == t2 and e1 == e2
    kinds = {e["kind"] for e in e1}
    assert {"target_found", "obstacle_sensed", "robot_failure", "target_moved"} <= kinds
    assert scenario(4)[1] != e1
