"""From a mission to its success-rate matrix: tables, cost D, then the exact query.

The glue between the pure core (`bnmrta.core.inference`) and its inputs: the table set the
mission names and cost D from `bnmrta.world.travel`, the same function every robot's bids use,
so `bnmrta rates` prints what the robots would bid in the same state.

>>> from bnmrta.io.mission_file import load_mission
>>> table = mission_rates(load_mission("missions/ch8_distributed.yaml"))
>>> table.tasks, round(float(table.rates[0, 0]), 6)
(('T1', 'T3'), 0.547552)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bnmrta.core.domain import Mission, Robot, Task
from bnmrta.core.inference import success_rate_matrix
from bnmrta.core.tables import FloatArray, TableSet
from bnmrta.evaluation.policies import robot_rates
from bnmrta.io.tables_file import mission_tables
from bnmrta.world.grid import Grid, mission_grid
from bnmrta.world.travel import travel_seconds


@dataclass(frozen=True)
class RateTable:
    """A robots x tasks success-rate table with its labels (one row per robot)."""

    robots: tuple[str, ...]
    tasks: tuple[str, ...]
    rates: FloatArray
    travel_seconds: FloatArray

    def to_json_dict(self) -> dict[str, object]:
        return {"robots": list(self.robots), "tasks": list(self.tasks),
                "success_rate": self.rates.tolist()}


def mission_rates(mission: Mission, tasks: Sequence[Task] | None = None, *,
                  tables: TableSet | None = None, grid: Grid | None = None,
                  robots: Sequence[Robot] | None = None) -> RateTable:
    """Success rates of `tasks` (default: those released at the start) for the team.

    `robots` prices the team in another state than the mission's start (moved, drained, a
    skill degraded): the same robots with other poses, batteries or conditions. The rates are
    the mission's rate model's (`rates:`, the networks unless it says otherwise), as its robots
    would bid."""
    offered = tuple(mission.released_at_start if tasks is None else tasks)
    team = tuple(mission.robots if robots is None else robots)
    ts = tables or mission_tables(mission)
    travel = travel_seconds(mission, grid or mission_grid(mission), team, offered)
    if mission.rates == "networks":
        rates = success_rate_matrix(team, offered, ts, travel)
    else:
        rates = np.array([robot_rates(mission, r, offered, travel[i], ts)
                          for i, r in enumerate(team)]).reshape(len(team), len(offered))
    return RateTable(tuple(r.id for r in team), tuple(t.id for t in offered), rates, travel)
