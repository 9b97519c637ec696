"""Independent references for the network tests: pyAgrum networks built straight from a table
set (not from `TaskNetwork`), and random table sets, robots and tasks."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyagrum as gum

from bnmrta.core.domain import Robot, RobotType, Task
from bnmrta.core.tables import FloatArray, TableSet, battery_bin, cost_bin

SKILL_POOL = ("driving", "camera", "arm", "sensor", "gripper", "lidar", "radio", "thermal")


def own_k_table(robot: Robot, skill: str, tables: TableSet) -> FloatArray:
    """The rule of Sec. 6.2 / Table 6.9 restated: a failed skill has the failed table in both
    rows, otherwise the skill's table with the robot's own condition in the J=Yes row."""
    if robot.skill_failed(skill):
        return tables.k_failed.copy()
    k = tables.k_for(skill).copy()
    if skill in robot.skill_condition:
        c = robot.skill_condition[skill]
        k[0] = [c, 1.0 - c]
    return k


def _fill(bn: gum.BayesNet, name: str, arr: FloatArray, axes: Sequence[str]) -> None:
    """Copy `arr` (axes named by `axes`, child last) into the CPT of `name`."""
    cpt = bn.cpt(name)
    order = [list(axes).index(v) for v in reversed(cpt.names)]
    cpt[:] = np.ascontiguousarray(np.transpose(arr, order))


def agrum_network(task: Task, robot: Robot, tables: TableSet) -> gum.BayesNet:
    """Fig. 6.1 generalised to the task's skills, with this robot's K tables."""
    bn = gum.BayesNet(f"{task.id}-{robot.id}")

    def var(name: str, card: int) -> None:
        bn.add(gum.RangeVariable(name, name, 0, card - 1))

    k = len(task.skills)
    for name, card in (("A", 4), ("B", 2), ("C", 2), ("D", tables.n_cost_bins),
                       ("E", tables.n_battery_bins), ("F", 2), ("G", 2), ("H", 2)):
        var(name, card)
    skills = [f"S{i}" for i in range(k)]
    conds = [f"Q{i}" for i in range(k)]
    for s, q in zip(skills, conds, strict=True):
        var(s, 2)
        var(q, 2)
        bn.addArc(s, q)
    for a, b in (("A", "C"), ("B", "C"), ("C", "D"), ("D", "F"), ("E", "F"), ("C", "G"),
                 ("C", "H"), ("F", "H"), ("G", "H")):
        bn.addArc(a, b)
    for q in conds:
        bn.addArc(q, "G")
    # Priors of the observed roots: any positive values (they cancel); not uniform on purpose.
    _fill(bn, "A", np.array([0.1, 0.2, 0.3, 0.4]), ["A"])
    _fill(bn, "B", np.array([0.7, 0.3]), ["B"])
    ne = tables.n_battery_bins
    _fill(bn, "E", np.arange(1.0, ne + 1) / (ne * (ne + 1) / 2), ["E"])
    _fill(bn, "C", tables.c, ["A", "B", "C"])
    _fill(bn, "D", tables.d, ["C", "D"])
    _fill(bn, "F", tables.f_for(task.id), ["D", "E", "F"])
    _fill(bn, "G", tables.g_for(task.id, k), ["C", *conds, "G"])
    _fill(bn, "H", tables.h_for(task.id), ["C", "F", "G", "H"])
    for skill, s, q in zip(task.skills, skills, conds, strict=True):
        _fill(bn, s, np.array([0.6, 0.4]), [s])
        _fill(bn, q, own_k_table(robot, skill, tables), [s, q])
    return bn


def agrum_evidence(task: Task, robot: Robot, tables: TableSet, travel: float) -> dict[str, int]:
    ev = {"A": min(robot.other_tasks, 3), "B": 0 if robot.type is RobotType.ST else 1,
          "D": int(cost_bin(travel, tables.cost_bin_width, tables.n_cost_bins)),
          "E": int(battery_bin(robot.battery, tables.battery_edges))}
    for i, skill in enumerate(task.skills):
        ev[f"S{i}"] = 0 if skill in robot.skills else 1
    return ev


def agrum_success(bn: gum.BayesNet, evidence: dict[str, int]) -> float:
    """P(C=0, H=0 | evidence) by exact junction-tree inference (a joint target)."""
    ie = gum.LazyPropagation(bn)
    ie.addJointTarget({"C", "H"})
    ie.setEvidence(evidence)
    ie.makeInference()
    return float(ie.jointPosterior({"C", "H"})[{"C": 0, "H": 0}])


def random_rows(rng: np.random.Generator, shape: tuple[int, ...]) -> FloatArray:
    """Random distributions along the last axis: some near-deterministic, some flat."""
    alpha = float(rng.choice([0.2, 1.0, 5.0]))
    arr: FloatArray = rng.dirichlet(np.full(shape[-1], alpha), size=shape[:-1])
    arr = np.clip(arr, 1e-9, None)
    return np.asarray(arr / arr.sum(axis=-1, keepdims=True), dtype=np.float64)


def random_tables(rng: np.random.Generator, ks: Sequence[int], task_ids: Sequence[str],
                  n_cost_bins: int = 15, cost_bin_width: float = 3.0) -> TableSet:
    """A normalised table set with every table random (D not uniform), per-task F and H for
    some tasks, one G per skill count in `ks`, and a K table for every pool skill."""
    nd = n_cost_bins
    f = {"*": random_rows(rng, (nd, 3, 2))}
    h = {"*": random_rows(rng, (2, 2, 2, 2))}
    for t in task_ids[::2]:
        f[t] = random_rows(rng, (nd, 3, 2))
        h[t] = random_rows(rng, (2, 2, 2, 2))
    return TableSet(
        name="random",
        c=random_rows(rng, (4, 2, 2)),
        d=random_rows(rng, (2, nd)),
        f=f,
        g={f"k={k}": random_rows(rng, (2,) * (k + 2)) for k in sorted(set(ks))},
        h=h,
        k={s: random_rows(rng, (2, 2)) for s in ("*", *SKILL_POOL[:-2])},
        k_failed=random_rows(rng, (2, 2)),
        g_rule=None,
        cost_bin_width=cost_bin_width,
    )


def random_robot(rng: np.random.Generator, rid: str) -> Robot:
    skills = tuple(s for s in SKILL_POOL if rng.random() < 0.6)
    cond = {s: float(rng.random()) for s in skills if rng.random() < 0.4}
    failed_skills = tuple(s for s in skills if rng.random() < 0.15)
    return Robot(id=rid, type=RobotType.MT if rng.random() < 0.4 else RobotType.ST,
                 other_tasks=int(rng.integers(0, 6)), skills=skills, skill_condition=cond,
                 battery=float(rng.uniform(1.5, 5.5)), position=(0.0, 0.0),
                 failed=bool(rng.random() < 0.2), failed_skills=failed_skills)


def random_task(rng: np.random.Generator, tid: str, k: int) -> Task:
    skills = tuple(str(s) for s in rng.choice(SKILL_POOL, size=k, replace=False))
    return Task(id=tid, skills=skills, target=(0.0, 0.0))
