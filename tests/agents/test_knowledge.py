"""What a robot derives from its KB: the grid found by map version, the robot made once per
row, and its rates (remembered or not) equal to the ones computed from scratch."""

from __future__ import annotations

import numpy as np

from bnmrta.agents.knowledge import known_grid, own_rates
from bnmrta.agents.setups import seed_kb
from bnmrta.core.domain import Box, MapSpec, Mission, Robot, Task
from bnmrta.core.inference import RateMemo, success_rate_matrix
from bnmrta.core.tables import expert_tables
from bnmrta.kb import KnowledgeBase
from bnmrta.world.travel import GridCache, travel_seconds


def _mission() -> Mission:
    return Mission(
        robots=[Robot(id="R1", skills=("driving", "camera"), battery=3.6, position=(1.0, 1.0)),
                Robot(id="R2", skills=("driving",), battery=3.1, position=(9.0, 1.0))],
        tasks=[Task(id="T1", skills=("driving", "camera"), target=(8.0, 8.0)),
               Task(id="T2", skills=("driving",), target=(2.0, 9.0), deliver_to=(9.0, 9.0))],
        map=MapSpec(bounds=((0.0, 0.0), (10.0, 10.0))))


def test_the_known_grid_follows_the_map_version() -> None:
    mission = _mission()
    grids = GridCache(mission)
    with KnowledgeBase(robot_id="R1", durable=False) as kb:
        seed_kb(kb, mission, "R1")
        first = known_grid(kb, grids)
        assert first is grids.grid_of(kb.obstacles()) and known_grid(kb, grids) is first
        kb.add_obstacles([Box(min=(4.5, 0.0), max=(5.5, 6.0))], "R1", 1.0)
        second = known_grid(kb, grids)
        assert second is not first and second is grids.grid_of(kb.obstacles())
        assert bool(second.blocked[5, 3]) and not bool(first.blocked[5, 3])
        kb.add_obstacles([Box(min=(4.5, 0.0), max=(5.5, 6.0))], "R1", 2.0)   # known already
        assert known_grid(kb, grids) is second


def test_the_robot_is_made_once_per_row_and_again_when_the_row_changes() -> None:
    mission = _mission()
    with KnowledgeBase(robot_id="R1", durable=False) as kb:
        seed_kb(kb, mission, "R1")
        rec, robot = kb.robot_record("R1"), kb.robot("R1")
        assert robot == rec.as_robot() and kb.robot("R1") is robot
        kb.update_robot("R1", position=(3.0, 4.0), battery=2.5)
        rec2, robot2 = kb.robot_record("R1"), kb.robot("R1")
        assert robot2 == rec2.as_robot() and robot2.position == (3.0, 4.0)
        assert robot2.battery == 2.5
        kb.update_robot("R1", conditions={"camera": 0.25})
        assert kb.robot("R1").skill_condition["camera"] == 0.25


def test_own_rates_with_a_memo_are_the_rates_computed_from_scratch() -> None:
    """200 random poses and batteries of R1 (with and without a memo, on a map that gains an
    obstacle half way): the rates and costs equal `travel_seconds` + `success_rate_matrix`
    of the KB's robot, bit for bit."""
    mission = _mission()
    tables = expert_tables()
    grids = GridCache(mission)
    memo = RateMemo(tables)
    rng = np.random.default_rng(31)
    with KnowledgeBase(robot_id="R1", durable=False) as kb:
        seed_kb(kb, mission, "R1")
        for k in range(200):
            if k == 100:
                kb.add_obstacles([Box(min=(4.5, 2.0), max=(5.5, 10.0))], "R1", 1.0)
            kb.update_robot("R1", position=(float(rng.uniform(0, 10)), float(rng.uniform(0, 4))),
                            battery=float(rng.choice([2.5, 3.3, 4.2])))
            robot, rates, travel = own_rates(kb, "R1", mission.tasks, mission, tables, grids,
                                             memo if k % 2 else None)
            want_travel = travel_seconds(mission, grids.grid_of(kb.obstacles()), [robot],
                                         mission.tasks)
            want = success_rate_matrix([robot], mission.tasks, tables, want_travel)[0]
            assert travel.tolist() == want_travel[0].tolist()
            assert [x.hex() for x in rates.tolist()] == [x.hex() for x in want.tolist()]
        assert memo.hits > 0
