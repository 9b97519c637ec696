"""The planning and coordination agents under retried, duplicated and replayed messages
(issue 13, item 1): a copy of a message already acted on changes nothing."""

from __future__ import annotations

import contextlib
import math
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bnmrta.agents.decision import (
    ReallocationAgent,
    path_cells,
    point_ahead,
    priced_before,
    rate_memo,
)
from bnmrta.agents.framework import RobotContext
from bnmrta.agents.knowledge import own_rates
from bnmrta.agents.settings import Settings
from bnmrta.agents.setups import seed_kb
from bnmrta.core.domain import Box, MapSpec, Mission, Robot, Task
from bnmrta.core.tables import battery_bin_of, expert_tables
from bnmrta.kb import KnowledgeBase
from bnmrta.mission import run_mission
from bnmrta.runtime.base import Performative
from bnmrta.runtime.sim import SimRuntime
from bnmrta.topics import AWARD, COOP, EXECUTE
from bnmrta.world.grid import Grid, PlanningError
from bnmrta.world.travel import GridCache, same_cost, travel_seconds
from tests.mission.conftest import mission
from tests.world.test_travel import scenes

from .conftest import award


def _execute(solo: Any, process: str) -> None:
    solo.tell(EXECUTE, {"process": process, "reply_to": "R1/task_allocation"},
              performative=Performative.REQUEST)


def test_a_replayed_execute_does_not_restart_a_failed_task(solo: Any) -> None:
    """Robot 3 cannot reach Task 1 (walls all around its point) and gives it up; a copy of
    the execute signal arriving afterwards used to start it again, without any award."""
    m = mission("ch8_centralized")
    walls = (((17, 17), (23, 18)), ((17, 22), (23, 23)), ((17, 18), (18, 22)),
             ((22, 18), (23, 22)))
    m = m.model_copy(update={"map": MapSpec(bounds=m.map.bounds if m.map else
                                            ((-30, -30), (30, 30)),
                                            obstacles=tuple(Box(min=a, max=b)
                                                            for a, b in walls))})
    r3 = solo(m, "R3")
    r3.tell(AWARD, award("1:R1", {"T1": ["R3"]}), performative=Performative.ACCEPT)
    r3.run(0.5)
    _execute(r3, "1:R1")
    r3.run(2.0)
    assert len(r3.kinds("task_started", task="T1")) == 1
    assert [e["reason"][:7] for e in r3.kinds("task_failed", task="T1")] == ["no path"]
    _execute(r3, "1:R1")          # the copy
    r3.run(4.0)
    assert len(r3.kinds("task_started", task="T1")) == 1
    assert len(r3.kinds("task_failed", task="T1")) == 1


def _arm_team(solo: Any) -> Any:
    """Robot 5 on Task 4 with Robot 4 (the test): awarded, executing, arrived, done."""
    r5 = solo(mission("ch8_centralized"), "R5")
    r5.tell(AWARD, award("1:R1", {"T4": ["R4", "R5"]}), performative=Performative.ACCEPT)
    r5.run(0.5)
    _execute(r5, "1:R1")
    r5.run(10.0)
    assert any(m.topic == COOP and m.receiver == "R4" for m in r5.sent)   # R5 arrived
    r5.tell(COOP, {"task": "T4", "robot": "R4"}, sender="R4/coordination")
    r5.run(11.0)
    assert len(r5.kinds("robot_done", task="T4")) == 1
    return r5


def test_a_finished_member_answers_an_arrival_but_never_an_answer(solo: Any) -> None:
    """Reproduces item 1's storm: two finished members of a two-robot task answered each
    other's arrival messages forever (Chapter 9's mission with duplicated messages froze)."""
    r5 = _arm_team(solo)

    def answers() -> list[dict[str, Any]]:
        return [m.content for m in r5.sent if m.topic == COOP and m.content.get("answer")]
    assert answers() == []
    r5.tell(COOP, {"task": "T4", "robot": "R4", "answer": True}, sender="R4/coordination")
    r5.run(12.0)
    assert answers() == []         # an answer is not answered
    r5.tell(COOP, {"task": "T4", "robot": "R4"}, sender="R4/coordination")
    r5.run(13.0)
    assert answers() == [{"task": "T4", "robot": "R5", "answer": True}]   # a late arrival is


def test_an_award_of_a_part_already_done_is_not_done_again(solo: Any) -> None:
    """Robot 5 has done its part of Task 4, which waits for Robot 4 to declare it; a later
    process awards Task 4 to both again. Robot 5 used to drive there and finish again: a
    second success attempt of one part in the training records."""
    r5 = _arm_team(solo)
    r5.tell(AWARD, award("2:R1", {"T4": ["R4", "R5"]}), performative=Performative.ACCEPT)
    r5.run(11.5)
    _execute(r5, "2:R1")
    r5.run(14.0)
    assert len(r5.kinds("task_started", task="T4")) == 1
    assert len(r5.kinds("robot_done", task="T4")) == 1
    assert [a["task"] for a in r5.kb.attempts()] == ["T4"]
    assert r5.kb.robot_record("R5").task is None


def test_a_bump_marks_the_step_the_robot_was_taking_not_the_path_s_start() -> None:
    """Item 3's phantom: blocked at (17.5, 17.5) on its way from (10, 10) to (20, 20), Robot 3
    (no range sensor) marked a cell around (10, 10), behind it, where it had set off."""
    path = [(10.0 + k, 10.0 + k) for k in range(11)]
    assert point_ahead(path, (17.5, 17.5)) == (18.0, 18.0)
    assert point_ahead(path, (17.0, 17.0)) == (18.0, 18.0)      # on a waypoint: the next
    assert point_ahead(path, (10.0, 10.0)) == (11.0, 11.0)
    assert point_ahead(path, (20.0, 20.0)) is None
    bent = [(0.0, 0.0), (0.0, 5.0), (5.0, 5.0)]
    assert point_ahead(bent, (2.0, 5.0)) == (5.0, 5.0)


def test_a_bump_on_a_diagonal_step_leaves_the_cell_ahead_free() -> None:
    """A robot without a range sensor steps diagonally from (5, -11) to its task's point
    (6, -12) and is stopped by the corner of an unknown box that ends 0.3 m short of the point
    (found by the chaos campaign). It marks the two cells beside the step, not the point,
    goes round and does the task; marking the point made the task impossible."""
    m = Mission.model_validate({
        "cpts": "expert", "threshold": 0.0,
        "map": {"bounds": [[-15, -20], [15, 5]], "resolution": 1.0,
                "obstacles": [{"min": [5.3, -11.7], "max": [10.1, -8.0], "known": False}]},
        "robots": [{"id": "R1", "skills": ["driving", "camera"], "battery": 4.5,
                    "position": [4, -10]}],
        "tasks": [{"id": "T1", "skills": ["driving", "camera"], "target": [6, -12]}],
        "world": {"time_limit": 120}})
    r = run_mission(m)
    blocked = [e for e in r.events if e["kind"] == "blocked"]
    assert blocked and (blocked[0]["x"], blocked[0]["y"]) == (5.0, -11.0)
    assert r.success and list(r.completed) == ["T1"], r.verdict


def test_a_recheck_computes_again_only_when_what_the_rate_depends_on_changed() -> None:
    """The re-allocation check's rate for the held task through 300 random changes of the
    robot's state (pose, battery inside and across bins, conditions, failure, map, service):
    always the rate `own_rates` computes from scratch, bit for bit; computed again exactly
    when one of those changed (a battery drain inside its bin is no change)."""
    m = Mission(robots=[Robot(id="R1", skills=("driving", "camera"), battery=3.6,
                              position=(1.0, 1.0))],
                tasks=[Task(id="T1", skills=("driving", "camera"), target=(8.0, 8.0))],
                map=MapSpec(bounds=((0.0, 0.0), (10.0, 10.0))))
    tables = expert_tables()
    rng = np.random.default_rng(51)
    with KnowledgeBase(robot_id="R1", durable=False) as kb:
        seed_kb(kb, m, "R1")
        kb.update_robot("R1", task="T1", set_task=True)
        ctx = RobotContext("R1", SimRuntime(), kb, Settings.from_mission(m, tables), None,
                           shared={"grids": GridCache(m)})
        agent = ReallocationAgent(ctx)
        agent.start()
        memo = rate_memo(agent)
        computed = 0
        for k in range(300):
            change = rng.integers(0, 8)
            rec = kb.robot_record("R1")
            same = False
            if change == 0:
                kb.update_robot("R1", position=(float(rng.uniform(0, 10)),
                                                float(rng.uniform(0, 10))))
            elif change == 1:
                new = float(np.clip(rec.battery - rng.uniform(0, 0.2), 2.05, 4.95))
                same = battery_bin_of(new) == battery_bin_of(rec.battery)
                kb.update_robot("R1", battery=new)
            elif change == 2:
                kb.update_robot("R1", conditions={"camera": float(rng.choice([0.3, 0.9]))})
                same = rec.conditions == kb.robot_record("R1").conditions
            elif change == 3:
                kb.update_robot("R1", failed=bool(rng.random() < 0.3))
                same = rec.failed == kb.robot_record("R1").failed
            elif change == 4:
                x = float(rng.uniform(0, 9))
                same = not kb.add_obstacles([Box(min=(x, 3.0), max=(x + 1.0, 5.0))], "R1", k)
            elif change == 5:
                kb.update_robot("R1", out_of_service=bool(rng.random() < 0.3))
                same = rec.out_of_service == kb.robot_record("R1").out_of_service
            else:
                kb.update_robot("R1", seen_at=float(k))      # no change the rate sees
                same = True
            before = memo.hits + memo.misses
            rate = agent._held_rate(kb.task("T1"))
            did = memo.hits + memo.misses > before
            computed += did
            assert did == (not same or k == 0)
            fresh = own_rates(kb, "R1", [kb.task("T1")], m, tables, GridCache(m))[1]
            assert rate.hex() == float(fresh[0]).hex()
        assert 50 < computed < 300


def _box_between(data: Any, a: tuple[float, float], b: tuple[float, float]) -> Box:
    """A square obstacle centred between two points: it often cuts the route, often not."""
    cx = data.draw(st.floats(min(a[0], b[0]), max(a[0], b[0])))
    cy = data.draw(st.floats(min(a[1], b[1]), max(a[1], b[1])))
    half = data.draw(st.floats(0.2, 3.0))
    return Box(min=(cx - half, cy - half), max=(cx + half, cy + half))


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenes(), st.data())
def test_an_earlier_maps_open_route_shows_the_cost_of_the_map_before_the_change(
        scene: tuple[Mission, list[Robot]], data: Any) -> None:
    # `_map`'s shortcut against the plain computation: a robot's earlier map `seen` (its
    # fields searched), the map before a message's obstacles `was` (not searched) and the map
    # after them `is_`. Whenever `priced_before` picks a grid and `same_cost` says its route
    # is open on `is_`, the cost on `was` and on `is_` are one finite float, so the plain
    # computation triggers nothing either; `seen` sometimes blocks what `was` does not (then
    # it must not be picked).
    m, state = scene
    assert m.map is not None
    plain = m.model_copy(update={"costs": {}})
    for robot, task in zip(state, m.tasks, strict=False):
        seen, was = Grid(m.map), Grid(m.map)
        first = _box_between(data, robot.position, task.target)
        was.add_obstacles([first])
        if data.draw(st.booleans()):
            seen.add_obstacles([first])
        if data.draw(st.booleans()):        # an obstacle `was` does not know
            seen.add_obstacles([_box_between(data, robot.position, task.target)])
        is_ = Grid(m.map)
        end = task.deliver_to if task.deliver_to is not None and data.draw(st.booleans()) \
            else robot.position         # the second obstacle on the way or on the delivery leg
        is_.add_obstacles([first, _box_between(data, end, task.target)])
        for goal in (task.target, task.deliver_to):   # the earlier map's fields searched
            if goal is not None:
                with contextlib.suppress(PlanningError):
                    seen.distance_field(goal)
        priced = priced_before([seen], was, task)
        if priced is not None:
            assert not (priced.blocked & ~was.blocked).any()
        if priced is None or not same_cost(priced, is_, robot.position, task):
            continue
        before = travel_seconds(plain, was, [robot], [task])
        after = travel_seconds(plain, is_, [robot], [task])
        assert math.isfinite(float(before[0, 0]))
        assert after.tobytes() == before.tobytes()


def test_same_cost_sees_a_route_cut_and_one_left_open_across_maps() -> None:
    m = Mission(robots=[Robot(id="R1", skills=["driving"], battery=3.5, position=(0.3, 0.0))],
                tasks=[Task(id="T1", skills=["driving"], target=(10.0, 0.0),
                            deliver_to=(10.0, 8.0))],
                map=MapSpec(bounds=((-2.0, -6.0), (14.0, 12.0))))
    assert m.map is not None
    r, t = m.robots[0], m.tasks[0]
    earlier, was = Grid(m.map), Grid(m.map)
    was.add_obstacles([Box(min=(3.0, -5.0), max=(5.0, -3.0))])       # off the route
    assert priced_before([earlier], was, t) is None                     # nothing searched
    earlier.distance_field(t.target)
    assert priced_before([earlier], was, t) is None                     # the leg's missing
    earlier.distance_field(t.deliver_to)                                # type: ignore[arg-type]
    assert priced_before([earlier], was, t) is earlier
    assert priced_before([earlier, was], Grid(m.map), t) is earlier     # the latest searched
    more = Grid(m.map)
    more.add_obstacles([Box(min=(3.0, 3.0), max=(5.0, 5.0))])
    more.distance_field(t.target)
    more.distance_field(t.deliver_to)                                   # type: ignore[arg-type]
    assert priced_before([earlier, more], was, t) is earlier    # `more` blocks what `was` not
    aside, across, on_leg = Grid(m.map), Grid(m.map), Grid(m.map)
    for g, box in ((aside, Box(min=(3.0, 3.0), max=(5.0, 5.0))),
                   (across, Box(min=(4.5, -1.0), max=(5.5, 1.0))),
                   (on_leg, Box(min=(9.0, 3.5), max=(11.0, 4.5)))):
        g.add_obstacles([Box(min=(3.0, -5.0), max=(5.0, -3.0)), box])
    assert same_cost(earlier, aside, r.position, t)
    assert not same_cost(earlier, across, r.position, t)
    assert not same_cost(earlier, on_leg, r.position, t)
    assert not same_cost(aside, earlier, r.position, t)    # `new` must block all `old` does
    was.distance_field(t.target)
    assert priced_before([earlier], was, t) is was          # `was`'s own field first


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenes(), st.data())
def test_a_paths_cells_see_a_new_obstacle_as_is_free_does(scene: tuple[Mission, list[Robot]],
                                                          data: Any) -> None:
    # `_map_changed`'s look-up against a `Grid.is_free` per point: planned on the robot's map,
    # then obstacles added (often across the path, often beside it).
    m, state = scene
    assert m.map is not None
    grid = Grid(m.map)
    for robot, task in zip(state, m.tasks, strict=False):
        try:
            path = grid.path(robot.position, task.target)
        except PlanningError:
            continue
        cells = path_cells(path, grid)
        new = Grid(m.map)
        new.add_obstacles([_box_between(data, robot.position, task.target)
                           for _ in range(data.draw(st.integers(0, 2)))])
        if data.draw(st.booleans()):        # one point of the path alone, any of them
            x, y = path[data.draw(st.integers(0, len(path) - 1))]
            new.add_obstacles([Box(min=(x - 0.1, y - 0.1), max=(x + 0.1, y + 0.1))])
        assert bool(new.blocked[cells].any()) == any(not new.is_free(p) for p in path)
    assert path_cells([], grid)[0].shape == (0,)
