"""The explicit Bayesian network of one task for one robot (thesis Figs. 6.1-6.3).

`bnmrta.core.inference` never builds this graph: it evaluates the closed-form sums of Eq. 6.1-6.3
for a whole team at once. This module spells the same model out node by node, so that it can be
exported (BIF, XMLBIF, drawings), handed to other inference engines, and summed by brute force
(`joint_query`) as an oracle for the fast engine.

Nodes and names (docs/networks.md):

* ``A`` tasks held in other missions, ``B`` type of robot, ``C`` takes the task, ``D`` cost,
  ``E`` battery, ``F`` cost satisfaction, ``G`` ability satisfaction, ``H`` success;
* one skill node and one skill-condition node per required skill, in the task's order:
  ``J``/``K`` for the first, ``L``/``M`` for the second, ``N``/``O`` for the third (the thesis's
  letters), then ``J4``/``K4``, ``J5``/``K5``, ... (the general network's J/K letters with the
  skill's position), which keeps every name a plain identifier for BIF and GeNIe.

Every CPT is an array whose axes are the node's parents in `Node.parents` order followed by the
node's own states, the convention of `bnmrta.core.tables`; index 0 is Yes / Good / the first bin.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from bnmrta.core.domain import Robot, RobotType, Task
from bnmrta.core.inference import robot_evidence
from bnmrta.core.tables import (
    A_STATES,
    B_STATES,
    GOOD_BAD,
    ROW_TOLERANCE,
    YES_NO,
    FloatArray,
    TableSet,
    battery_bin,
    battery_labels,
    binary,
    cost_bin,
    cost_bin_labels,
)

#: Team-composition priors (P(B), P(J)) are kept this far from 0 and 1 (Sec. 6.2: "the value of
#: a probability cannot be zero or one"); Tables 6.2, 6.7 and 6.15 print 0.999 / 0.001.
PRIOR_FLOOR = 1e-3

#: The brute-force oracle refuses joints larger than this many entries.
MAX_JOINT_ENTRIES = 1 << 24

_THESIS_SKILL_LETTERS = (("J", "K"), ("L", "M"), ("N", "O"))

State = int | str


class ImpossibleEvidenceError(ValueError):
    """The evidence has probability zero under the network, so no posterior exists."""


@dataclass(frozen=True)
class Node:
    """One variable: identifier-safe `states` for files, `state_labels` as the thesis prints them,
    and its CPT with axes (parents..., own states)."""

    name: str
    label: str
    states: tuple[str, ...]
    state_labels: tuple[str, ...]
    parents: tuple[str, ...]
    cpt: FloatArray
    skill: str | None = None

    @property
    def card(self) -> int:
        return len(self.states)

    def state_index(self, state: State) -> int:
        """A state given as an index, an identifier or a printed label, as its index."""
        if isinstance(state, bool):
            raise ValueError(f"node {self.name}: state {state!r} is not an index or a name")
        if isinstance(state, int | np.integer):
            i = int(state)
            if not 0 <= i < self.card:
                raise ValueError(f"node {self.name}: state index {i} outside 0..{self.card - 1}")
            return i
        for names in (self.states, self.state_labels):
            if state in names:
                return names.index(state)
        raise ValueError(f"node {self.name}: unknown state {state!r} (one of "
                         f"{', '.join(self.states)})")


@dataclass(frozen=True)
class TaskNetwork:
    """The network of `task_id` as robot `robot_id` sees it, with the pair's evidence.

    `nodes` are in a topological order (A, B, C, D, E, F, J, K, L, M, ..., G, H). `evidence`
    maps A, B, E, every skill node and (when the travel cost was given and finite) D to state
    indices: exactly the evidence of Eq. 6.1-6.3.
    """

    task_id: str
    robot_id: str
    table_set: str
    nodes: tuple[Node, ...]
    skills: tuple[str, ...]
    evidence: Mapping[str, int]
    travel_seconds: float | None = None
    _by_name: Mapping[str, Node] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_name", {n.name: n for n in self.nodes})

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n.name for n in self.nodes)

    def node(self, name: str) -> Node:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"network of task {self.task_id}: no node {name!r}") from None

    def skill_nodes(self, skill: str) -> tuple[str, str]:
        """(skill node, condition node) of one of the task's skills."""
        return skill_node_names(self.skills.index(skill))

    @property
    def edges(self) -> tuple[tuple[str, str], ...]:
        return tuple((p, n.name) for n in self.nodes for p in n.parents)

    def unnormalised_rows(self) -> list[tuple[str, tuple[int, ...], float]]:
        """(node, parent-state row, sum) of every CPT row that does not sum to one."""
        out: list[tuple[str, tuple[int, ...], float]] = []
        for n in self.nodes:
            sums = n.cpt.sum(axis=-1)
            for row in np.argwhere(np.abs(sums - 1.0) > ROW_TOLERANCE):
                r = tuple(int(i) for i in row)
                out.append((n.name, r, float(sums[r])))
        return out

    @property
    def normalised(self) -> bool:
        return not self.unnormalised_rows()

    def evidence_states(self) -> dict[str, str]:
        """The evidence with state identifiers instead of indices (for pgmpy, files, prints)."""
        return {k: self.node(k).states[v] for k, v in self.evidence.items()}


def skill_node_names(position: int) -> tuple[str, str]:
    """Names of the skill and condition nodes of the task's `position`-th skill (0-based)."""
    if position < 0:
        raise ValueError("skill position must be >= 0")
    if position < len(_THESIS_SKILL_LETTERS):
        return _THESIS_SKILL_LETTERS[position]
    return f"J{position + 1}", f"K{position + 1}"


def team_prior(count: int, total: int, floor: float = PRIOR_FLOOR) -> float:
    """P(first state) from a team count, kept within [floor, 1 - floor] (Sec. 6.2).

    All 6 robots ST gives 0.999 (Table 6.2); 5 of 6 gives 5/6 = 0.833333 (Table 8.3); 3 of 6
    with a camera gives 0.5 (Table 6.12).
    """
    if total <= 0:
        raise ValueError("team composition needs at least one robot")
    if not 0 <= count <= total:
        raise ValueError(f"count {count} outside 0..{total}")
    return min(max(count / total, floor), 1.0 - floor)


def robot_k_table(robot: Robot, skill: str, tables: TableSet) -> FloatArray:
    """This robot's P(K | J) for `skill`, rows J=Yes and J=No, columns Good/Bad.

    Each row is what `robot_evidence` (the engine's rule) gives for this robot with and without
    the skill, so the row the evidence selects is the engine's number by construction: the
    robot's own `skill_condition` or the table's row, Table 6.9's `k_failed` when it failed.
    """
    rest = tuple(s for s in robot.skills if s != skill)
    with_skill = robot.model_copy(update={"skills": (*rest, skill)})
    # Drop the skill but keep its failure, so a failed skill has Table 6.9 in both rows.
    without = robot.model_copy(update={
        "skills": rest,
        "skill_condition": {s: c for s, c in robot.skill_condition.items() if s != skill}})
    yes = robot_evidence([with_skill], tables, [skill]).p_good[0, 0]
    no = robot_evidence([without], tables, [skill]).p_good[0, 0]
    return binary([yes, no])


def _state_id(text: str) -> str:
    """An identifier (letters, digits, underscores) for a bin label such as '0-3 s'."""
    return re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9]", "_", text.replace(".", "p"))).strip("_")


def cost_state_ids(n_bins: int, width: float) -> tuple[str, ...]:
    """'t0_3s', 't3_6s', ..., 't42plus' for 15 bins of 3 s."""
    def g(x: float) -> str:
        return _state_id(f"{x:g}")
    bins = [f"t{g(i * width)}_{g((i + 1) * width)}s" for i in range(n_bins - 1)]
    return (*bins, f"t{g((n_bins - 1) * width)}plus")


def battery_state_ids(edges: tuple[float, ...]) -> tuple[str, ...]:
    """'v2_3', 'v3_4', 'v4_5' for the battery bins of Table 6.5."""
    return tuple(f"v{_state_id(f'{a:g}')}_{_state_id(f'{b:g}')}"
                 for a, b in itertools.pairwise(edges))


def _root(p: Sequence[float]) -> FloatArray:
    return np.asarray(p, dtype=np.float64)


def build_task_network(task: Task, robot: Robot, tables: TableSet, team: Sequence[Robot],
                       travel_seconds: float | None = None) -> TaskNetwork:
    """The network of `task` for `robot`, priors from `team`, evidence for the pair.

    P(A) and P(E) are uniform (Tables 6.1, 6.5); P(B = ST) and each P(J_i = Yes) are the shares of
    `team` that are ST / have the skill, kept within [0.001, 0.999] by `team_prior`. The priors
    cancel out of the success rate; they matter only to the exported network's marginals.
    `travel_seconds` (the pair's cost) sets the evidence on D; without it, or when it is
    infinite (no path), D is left unobserved.

    >>> from bnmrta.core.tables import expert_tables
    >>> robot = Robot(id="R1", skills=("driving", "camera"), battery=3.3, position=(0, 0))
    >>> task = Task(id="T1", skills=("driving", "camera"), target=(10, 10))
    >>> net = build_task_network(task, robot, expert_tables(), [robot], 4.0)
    >>> net.names
    ('A', 'B', 'C', 'D', 'E', 'F', 'J', 'K', 'L', 'M', 'G', 'H')
    >>> net.evidence_states()
    {'A': 'n0', 'B': 'ST', 'E': 'v3_4', 'D': 't3_6s', 'J': 'Yes', 'L': 'Yes'}
    >>> round(posterior_success(net), 6)     # the same as success_rate_matrix
    0.476047
    """
    team = list(team)
    n = len(team)
    k = len(task.skills)
    nd, ne = tables.n_cost_bins, tables.n_battery_bins
    if not task.skills:
        raise ValueError(f"task {task.id}: a task network needs at least one skill")
    n_st = sum(1 for r in team if r.type is RobotType.ST)
    yes_no = YES_NO
    nodes: list[Node] = [
        Node("A", "tasks in other missions", ("n0", "n1", "n2", "more_than_2"), A_STATES, (),
             _root([1.0 / len(A_STATES)] * len(A_STATES))),
        Node("B", "type of robot", B_STATES, B_STATES, (), binary(team_prior(n_st, n))),
        Node("C", "takes the task", yes_no, yes_no, ("A", "B"), tables.c.copy()),
        Node("D", "cost", cost_state_ids(nd, tables.cost_bin_width),
             cost_bin_labels(nd, tables.cost_bin_width), ("C",), tables.d.copy()),
        Node("E", "battery", battery_state_ids(tables.battery_edges),
             battery_labels(tables.battery_edges), (), _root([1.0 / ne] * ne)),
        Node("F", "cost satisfaction", yes_no, yes_no, ("D", "E"),
             tables.f_for(task.id).copy()),
    ]
    cond_names: list[str] = []
    for i, s in enumerate(task.skills):
        j_name, k_name = skill_node_names(i)
        has = sum(1 for r in team if s in r.skills)
        nodes.append(Node(j_name, s, yes_no, yes_no, (), binary(team_prior(has, n)), skill=s))
        nodes.append(Node(k_name, f"condition of {s}", GOOD_BAD, GOOD_BAD, (j_name,),
                          robot_k_table(robot, s, tables), skill=s))
        cond_names.append(k_name)
    nodes.append(Node("G", "ability satisfaction", yes_no, yes_no, ("C", *cond_names),
                      tables.g_for(task.id, k).copy()))
    nodes.append(Node("H", "success", yes_no, yes_no, ("C", "F", "G"),
                      tables.h_for(task.id).copy()))

    evidence: dict[str, int] = {
        "A": robot.a_state,
        "B": 0 if robot.type is RobotType.ST else 1,
        "E": int(battery_bin(robot.battery, tables.battery_edges)),
    }
    if travel_seconds is not None:
        if math.isnan(travel_seconds):
            raise ValueError(f"task {task.id}, robot {robot.id}: travel cost is NaN")
        if math.isfinite(travel_seconds):
            evidence["D"] = int(cost_bin(travel_seconds, tables.cost_bin_width, nd))
    for i, s in enumerate(task.skills):
        evidence[skill_node_names(i)[0]] = 0 if s in robot.skills else 1
    return TaskNetwork(task_id=task.id, robot_id=robot.id, table_set=tables.name,
                       nodes=tuple(nodes), skills=tuple(task.skills), evidence=evidence,
                       travel_seconds=travel_seconds)


# --------------------------------------------------------------------------- brute force
def _resolve(network: TaskNetwork, states: Mapping[str, State]) -> dict[str, int]:
    return {name: network.node(name).state_index(s) for name, s in states.items()}


def _sum_joint(network: TaskNetwork, fixed: Mapping[str, int]) -> float:
    """Sum of the product of every CPT over all variables not in `fixed` (the naive joint)."""
    free = [n for n in network.nodes if n.name not in fixed]
    axis = {n.name: i for i, n in enumerate(free)}
    shape = [n.card for n in free]
    size = math.prod(shape)
    if size > MAX_JOINT_ENTRIES:
        raise ValueError(f"network of task {network.task_id}: the joint over {len(free)} "
                         f"unobserved nodes has {size} entries; give more evidence")
    joint = np.ones(shape)
    for node in network.nodes:
        scope = (*node.parents, node.name)
        sub = node.cpt[tuple(fixed.get(v, slice(None)) for v in scope)]
        left = [v for v in scope if v not in fixed]
        order = sorted(range(len(left)), key=lambda i: axis[left[i]])
        sub = np.transpose(sub, order)
        bshape = [1] * len(free)
        for v in left:
            bshape[axis[v]] = network.node(v).card
        joint = joint * sub.reshape(bshape)
    return float(joint.sum())


def joint_query(network: TaskNetwork, evidence: Mapping[str, State],
                query: Mapping[str, State]) -> float:
    """P(query | evidence) as the ratio of two sums of the full joint (Eq. 6.1 as written).

    Both sums run over every unobserved node, H included, so an unnormalised table (the
    thesis-as-run H) enters the denominator exactly as the thesis's code evaluated it. This is
    an oracle: exponential in the unobserved nodes, never used by the allocator.
    """
    ev = _resolve(network, evidence)
    q = _resolve(network, query)
    if any(ev.get(name, s) != s for name, s in q.items()):
        return 0.0
    den = _sum_joint(network, ev)
    if not den > 0.0:
        raise ImpossibleEvidenceError(f"network of task {network.task_id}: the evidence has "
                                      "probability 0")
    return _sum_joint(network, {**ev, **q}) / den


def posterior_success(network: TaskNetwork,
                      evidence: Mapping[str, State] | None = None) -> float:
    """The success rate P(C=Yes, H=Yes | evidence) by brute force; 0 when the evidence is
    impossible, as `success_rate_matrix` returns. Defaults to the pair's own evidence."""
    ev = network.evidence if evidence is None else evidence
    try:
        return joint_query(network, ev, {"C": 0, "H": 0})
    except ImpossibleEvidenceError:
        return 0.0
