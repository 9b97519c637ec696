"""The `bnmrta allocate --json` document names priorities as mission files do."""

from __future__ import annotations

from bnmrta.allocation import SOLVERS, AllocationProblem
from tests.conftest import printed_table


def test_rule_counts_by_priority_name() -> None:
    tasks, rows = printed_table("8_5")
    robots = sorted(rows)
    problem = AllocationProblem.build(robots, tasks, [rows[r] for r in robots],
                                      priorities=[0, 0], threshold=0.05)
    doc = SOLVERS["exact"](problem).to_json_dict()
    assert doc["assignments"] == {"T1": ["R3"], "T3": ["R6"]}
    assert doc["rules"]["VI_tasks_by_priority"] == {"high": 2}
    assert doc["optimal"] is True
