"""The truth world (`world: {model: truth, truth_cpts: NAME|FILE}`): the task network as the
generative model of outcomes, so that learning can be checked for consistency.

Each skill of each robot has a hidden condition K drawn once per mission from the truth set's
P(K | J = has the skill) (Table 6.9's row for a failed skill). When a robot sets off on a task
(`Hardware.task_started`, with the evidence of its attempt record), the world draws the hidden
nodes and the outcome of that attempt from the truth tables, for C = Yes:

    F ~ P(F | D, E)        D, E: the record's cost and battery, binned as the tables bin them
    G ~ P(G | C=Yes, K_1..K_k)
    H ~ P(H | C=Yes, F, G)

and makes it so: an attempt with H = No fails the robot, on its way (F = No: after a uniform
fraction of its first drive) or on arriving at the task's point (F = Yes); one with H = Yes
meets nothing but the nominal world. EM run on records drawn this way must recover the truth
tables, within what the number of records allows (tests/learning/test_truth_consistency.py);
`draw_record` draws such records directly, K included, for tests and benchmarks.

Every draw comes from the stream of its robot and task (``truth/R1/T3``; the conditions from
``condition/R1/skill``), so two policies that send a robot to a task draw the same outcome.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bnmrta.core.domain import Mission
from bnmrta.core.tables import TableSet, battery_bin, cost_bin
from bnmrta.world.streams import Streams


@dataclass(frozen=True)
class AttemptDraw:
    """The truth world's draw for one attempt: F, G, H, and where an H = No shows."""

    task: str
    f: bool
    g: bool
    h: bool
    fraction: float      # of the first drive, where a travel failure (F = No) happens

    @property
    def cause(self) -> str | None:
        """None when H = Yes; else travel (F = No), skill (G = No) or task (both Yes)."""
        if self.h:
            return None
        return "travel" if not self.f else "skill" if not self.g else "task"


def check_truth_tables(tables: TableSet) -> None:
    """A generative model must be normalised (every row a distribution)."""
    if not tables.normalised:
        raise ValueError(f"table set {tables.name!r} is not normalised: its rows are not "
                         "distributions and cannot generate outcomes")


def draw_outcome(tables: TableSet, task: str, good: Sequence[bool], cost: float | None,
                 volts: float, u: Sequence[float]) -> tuple[bool, bool, bool]:
    """(F, G, H) of one attempt with C = Yes, from three uniforms `u`, given the skills'
    conditions `good` (in the task's skill order), cost D in seconds (None: unknown, the last
    bin) and battery E in volts.

    >>> from bnmrta.core.tables import expert_tables
    >>> draw_outcome(expert_tables(), "T1", [True, True], 2.0, 4.5, [0.5, 0.5, 0.5])
    (True, True, True)
    >>> draw_outcome(expert_tables(), "T1", [True, False], 2.0, 4.5, [0.5, 0.5, 0.5])
    (True, False, False)
    """
    nd = tables.n_cost_bins
    d = nd - 1 if cost is None or not math.isfinite(cost) else int(
        cost_bin(cost, tables.cost_bin_width, nd))
    e = int(battery_bin(volts, tables.battery_edges))
    f = u[0] < float(tables.f_for(task)[d, e, 0])
    ks = tuple(0 if ok else 1 for ok in good)
    g = u[1] < float(tables.g_for(task, len(ks))[(0, *ks, 0)])
    h = u[2] < float(tables.h_for(task)[0, 0 if f else 1, 0 if g else 1, 0])
    return f, g, h


def draw_conditions(tables: TableSet, skills: Sequence[str], has: Sequence[bool],
                    u: Sequence[float], failed: Sequence[bool] | None = None) -> list[bool]:
    """Each skill's condition (True = Good) from P(K | J): the K row of a skill the robot has
    or lacks, Table 6.9's for a failed one."""
    out = []
    for i, (s, j) in enumerate(zip(skills, has, strict=True)):
        k = tables.k_failed if failed is not None and failed[i] else tables.k_for(s)
        out.append(bool(u[i] < float(k[0 if j else 1, 0])))
    return out


def draw_record(tables: TableSet, task: str, skills: Sequence[str], has: Sequence[bool],
                cost: float, volts: float, rng: np.random.Generator
                ) -> tuple[list[bool], bool, bool, bool]:
    """One record's hidden conditions and (F, G, H), K drawn afresh: the network's own joint
    for given roots (what EM's model says a record is)."""
    good = draw_conditions(tables, skills, has, rng.random(len(skills)).tolist())
    f, g, h = draw_outcome(tables, task, good, cost, volts, rng.random(3).tolist())
    return good, f, g, h


class TruthModel:
    """The truth world's hidden conditions and per-attempt draws for one mission."""

    def __init__(self, mission: Mission, tables: TableSet, streams: Streams) -> None:
        check_truth_tables(tables)
        self.tables = tables
        self.streams = streams
        tasks = mission.tasks + mission.scheduled_tasks
        self.skills = {t.id: t.skills for t in tasks}
        self.targets = {t.id: t.target for t in tasks}
        self.good: dict[tuple[str, str], bool] = {}
        for r in mission.robots:
            for s in r.skills:
                u = float(streams.get("condition", r.id, s).random())
                self.good[(r.id, s)] = draw_conditions(
                    tables, [s], [True], [u], [s in r.failed_skills])[0]
        self.pending: dict[str, AttemptDraw] = {}

    def is_good(self, robot: str, skill: str) -> bool:
        return self.good.get((robot, skill), False)

    def begin(self, robot: str, task: str, evidence: Mapping[str, Any],
              volts: float) -> AttemptDraw:
        """Draw the attempt `robot` starts at `task`; `evidence` is its record's (D from it,
        E the battery the robot reported there, else `volts`)."""
        g = self.streams.get("truth", robot, task)
        u = g.random(4).tolist()
        skills = self.skills[task]
        good = [self.is_good(robot, s) for s in skills]
        d = evidence.get("d")
        e = evidence.get("e")
        f, gg, h = draw_outcome(self.tables, task, good, None if d is None else float(d),
                                volts if e is None else float(e), u[:3])
        draw = AttemptDraw(task=task, f=f, g=gg, h=h, fraction=u[3])
        self.pending[robot] = draw
        return draw
