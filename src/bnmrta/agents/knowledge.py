"""What a robot derives from its own knowledge base: its map as a grid, its costs, its rates.

Plain functions over one robot's KB, used by the agents that need them (success-rate
calculation, re-allocation checks, planning). The cost itself is `bnmrta.world.travel`'s, the
one definition `bnmrta rates` uses too, so a robot bids exactly what a user is shown for the
same state.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bnmrta.core.domain import Mission, Robot, Task
from bnmrta.core.inference import RateMemo
from bnmrta.core.tables import FloatArray, TableSet
from bnmrta.evaluation.policies import robot_rates
from bnmrta.kb import KnowledgeBase
from bnmrta.world.grid import Grid
from bnmrta.world.travel import GridCache, travel_seconds


def known_grid(kb: KnowledgeBase, grids: GridCache) -> Grid:
    """The grid of the map this robot's KB knows now (the mission's plus sensed obstacles),
    found by the KB's map version (`GridCache.grid_at`)."""
    return grids.grid_at(kb, kb.map_version, kb.obstacles)


def task_cost(mission: Mission, grid: Grid, robot: Robot, task: Task) -> float:
    """Cost D in seconds of one task for the robot where it stands (`world.travel`)."""
    return float(travel_seconds(mission, grid, [robot], [task])[0, 0])


def own_rates(kb: KnowledgeBase, robot_id: str, tasks: Sequence[Task], mission: Mission,
              tables: TableSet, grids: GridCache,
              memo: RateMemo | None = None) -> tuple[Robot, FloatArray, FloatArray]:
    """The robot's success rate (under the mission's rate model, `rates:`) and cost D for each
    task, from what its KB knows now; a robot out of service (an operator's request) succeeds
    at nothing: every rate 0. `memo` remembers the networks' rates (the same floats)."""
    rec = kb.robot_record(robot_id)
    robot = rec.as_robot()
    travel = travel_seconds(mission, known_grid(kb, grids), [robot], list(tasks), cache=grids)
    rates = robot_rates(mission, robot, tasks, travel[0], tables, memo)
    if rec.out_of_service:
        rates = np.zeros_like(rates)
    return robot, rates, travel[0]
