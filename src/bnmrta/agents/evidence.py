"""What an attempt record keeps of what the robot knew when it set off on a task.

The planning agent files one record per attempt (`KnowledgeBase.store_attempt`): the evidence
of the task network when the robot started, and later the outcome. Besides the nodes a training
record needs (A, B, C, D, E, and J per skill: the robot *has* the skill, whatever its condition,
so a skill that failed is a skill in Bad condition, never one the robot lacks), it keeps what
the robot believed: the P(K=Good|J) of each skill (its condition estimates, as its KB holds
them when it sets off: those its bid used, unless an estimate was filed in the second between),
the rate it was awarded the task with (its bid, P(C=Yes, H=Yes | evidence), from the award's
process) and P(H=Yes | C=Yes, evidence) on the record's own evidence, the prediction the outcome
of a held task can confirm.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bnmrta.core.domain import Robot, Task
from bnmrta.core.inference import RateMemo, skill_conditions, success_rate_matrix
from bnmrta.core.tables import TableSet, binary
from bnmrta.kb import KnowledgeBase

_GIVEN_C: dict[int, tuple[TableSet, TableSet]] = {}


def given_c(tables: TableSet) -> TableSet:
    """The table set with P(C=Yes | A, B) = 1, so that the success-rate query gives
    P(H=Yes | C=Yes, evidence) (one copy per table set)."""
    hit = _GIVEN_C.get(id(tables))
    if hit is None or hit[0] is not tables:
        sure = tables.with_tables(c=binary(np.ones(tables.c.shape[:-1])),
                                  name=f"{tables.name} | C=Yes")
        hit = _GIVEN_C[id(tables)] = (tables, sure)
    return hit[1]


def p_success(robot: Robot, task: Task, tables: TableSet, cost: float,
              memo: RateMemo | None = None) -> float:
    """P(H=Yes | C=Yes, evidence) of `robot` doing `task` at cost D = `cost` seconds; `memo`,
    a `RateMemo` of `given_c(tables)`, remembers it (the same float: every attempt of a robot
    starts from a state much like its last).

    >>> from bnmrta.core.domain import Robot, Task
    >>> from bnmrta.core.tables import expert_tables
    >>> r = Robot(id="R1", skills=("driving", "camera"), battery=4.5, position=(0, 0))
    >>> t = Task(id="T1", skills=("driving", "camera"), target=(3, 4))
    >>> round(p_success(r, t, expert_tables(), 2.5), 4)
    0.5864
    """
    travel = np.array([[cost if math.isfinite(cost) else math.inf]])
    sure = given_c(tables)
    if memo is not None and memo.tables is sure:
        return float(memo.row(robot, [task], travel[0])[0])
    return float(success_rate_matrix([robot], [task], sure, travel)[0, 0])


def attempt_evidence(kb: KnowledgeBase, robot: Robot, task: Task, cost: float,
                     tables: TableSet, memo: RateMemo | None = None) -> dict[str, Any]:
    """The evidence of an attempt `robot` (as its KB sees it now) starts at `task`, whose cost
    D is `cost` seconds (inf: no path); `memo` as `p_success` takes it."""
    award = kb.get_meta("award") or {}
    process = award.get("process")
    bid = kb.rates(str(process)).get(robot.id, {}).get(task.id) if process else None
    return {
        "a": robot.other_tasks, "b": robot.type.value, "c": True,
        "d": cost if math.isfinite(cost) else None, "e": robot.battery,
        "skills": {s: s in robot.skills for s in task.skills},
        "conditions": skill_conditions(robot, tables, task.skills),
        "process": process,
        "rate": None if bid is None else float(bid),
        "p_success": p_success(robot, task, tables, cost, memo),
    }
