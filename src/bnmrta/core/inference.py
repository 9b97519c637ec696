"""Success rates: P(C=Yes, H=Yes | A, B, D, E, skills) for every robot-task pair (Eq. 6.1-6.3).

The query is exact. Summing the joint over the hidden nodes factorises along the network:

    num = P(C=Y|A,B) P(D|C=Y) * sum_{F,G} P(F|D,E) gbar(C=Y, G) P(H=Y|C=Y,F,G)
    den = sum_C P(C|A,B) P(D|C) * sum_{F,G} P(F|D,E) gbar(C, G) sum_H P(H|C,F,G)

with gbar(C, G) = sum over the 2^k skill-condition states of prod_i P(K_i|J_i) P(G|C,K_1..K_k).
`den` is kept whole rather than simplified to P(D|A,B): with a normalised H table the inner sum is
1, but the thesis's own H table is not normalised (`thesis_as_run_tables`) and its printed values
are reproduced only by evaluating the ratio as written. The whole robots x tasks matrix is one set
of numpy operations, grouped by the number of skills a task requires.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bnmrta.core.domain import Robot, RobotType, Task
from bnmrta.core.tables import (
    FloatArray,
    TableSet,
    battery_bin,
    battery_bin_of,
    cost_bin,
    cost_bin_of,
)

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Evidence:
    """The observed nodes for a whole team, as state indices and condition probabilities.

    `p_good[r, s]` is P(K_s = Good | J_s) for robot r and skill s of `skills`: the robot's own
    condition when it has the skill, the table's "lacks" row when not, Table 6.9 when failed.
    """

    a: IntArray
    b: IntArray
    e: IntArray
    skills: tuple[str, ...]
    p_good: FloatArray
    has: NDArray[np.bool_]


def robot_evidence(robots: Sequence[Robot], tables: TableSet,
                   skills: Sequence[str]) -> Evidence:
    """Evidence for nodes A, B, E and every skill-condition node of `skills`."""
    skills = tuple(dict.fromkeys(skills))
    n, m = len(robots), len(skills)
    p_good = np.empty((n, m))
    has = np.zeros((n, m), dtype=bool)
    for j, s in enumerate(skills):
        rows = _k_rows(tables, s)
        col = [_skill_good(r, s, rows) for r in robots]
        p_good[:, j] = col
        has[:, j] = [s in r.skills for r in robots]
    return Evidence(
        a=np.array([r.a_state for r in robots], dtype=np.int64),
        b=np.array([_b_state(r) for r in robots], dtype=np.int64),
        e=battery_bin(np.array([r.battery for r in robots], dtype=np.float64),
                      tables.battery_edges),
        skills=skills,
        p_good=p_good,
        has=has,
    )


def skill_conditions(robot: Robot, tables: TableSet, skills: Sequence[str]) -> dict[str, float]:
    """P(K=Good | J) of each of `skills` (once each, in order) for one robot: its row of
    `robot_evidence(...).p_good`, the same floats, without the team's arrays.

    >>> from bnmrta.core.tables import expert_tables
    >>> r = Robot(id="R1", skills=("driving",), skill_condition={"driving": 0.7}, battery=3.3,
    ...           position=(0, 0))
    >>> skill_conditions(r, expert_tables(), ["driving", "camera", "driving"])
    {'driving': 0.7, 'camera': 0.001}
    """
    return {s: _skill_good(robot, s, _k_rows(tables, s)) for s in dict.fromkeys(skills)}


def _k_rows(tables: TableSet, skill: str) -> tuple[float, float, float, float]:
    """P(K=Good) of a skill: had, lacked, had but failed, lacked and failed (`_skill_good`)."""
    k, fail = tables.k_for(skill), tables.k_failed
    return float(k[0, 0]), float(k[1, 0]), float(fail[0, 0]), float(fail[1, 0])


def _skill_good(robot: Robot, skill: str, rows: tuple[float, float, float, float]) -> float:
    """P(K = Good | J) of one skill node: the robot's own condition when it has the skill, the
    K table's "lacks" row when not, Table 6.9's rows when the skill failed."""
    if skill in robot.skills:
        if robot.skill_failed(skill):
            return rows[2]
        cond = robot.skill_condition.get(skill)
        return rows[0] if cond is None else float(cond)
    return rows[3] if robot.skill_failed(skill) else rows[1]


def _b_state(robot: Robot) -> int:
    return 0 if robot.type is RobotType.ST else 1


def condition_states(k: int) -> NDArray[np.int64]:
    """All 2^k skill-condition states (0 = Good), in the C-order of a G table's K axes."""
    return np.array(list(itertools.product((0, 1), repeat=k)), dtype=np.int64).reshape(-1, k)


def _gbar(p_good: FloatArray, g: FloatArray) -> FloatArray:
    """gbar[..., c, G] = sum_K prod_i P(K_i) P(G | c, K), for p_good of shape (..., k)."""
    k = p_good.shape[-1]
    states = condition_states(k)                                   # (2^k, k)
    p = np.where(states == 0, p_good[..., None, :], 1.0 - p_good[..., None, :])
    conf = p.prod(axis=-1)                                         # (..., 2^k)
    gflat = g.reshape(2, 2**k, 2).transpose(1, 0, 2).reshape(2**k, 4)  # (K..., C*G)
    out: FloatArray = _dot(conf, gflat.T).reshape(*conf.shape[:-1], 2, 2)
    return out


def _dot(x: FloatArray, y: FloatArray) -> FloatArray:
    """x @ y.T summed element by element, so each robot's number does not depend on how many
    robots are computed with it (BLAS picks other kernels, and other rounding, by size): a
    robot's bid equals its row of `bnmrta rates` to the last bit."""
    out: FloatArray = (x[..., None, :] * y).sum(axis=-1)
    return out


def success_rate_matrix(robots: Sequence[Robot], tasks: Sequence[Task], tables: TableSet,
                        travel_seconds: FloatArray) -> FloatArray:
    """The R x T matrix of success rates; `travel_seconds[r, t]` is robot r's cost for task t.

    An infinite cost (no path) gives 0. A robot without the camera is nearly useless for a
    camera task; a two-robot task is rated per robot:

    >>> from bnmrta.core.tables import expert_tables
    >>> r1 = Robot(id="R1", skills=("driving", "camera"), battery=3.3, position=(0, 0))
    >>> r2 = Robot(id="R2", skills=("driving",), battery=3.3, position=(10, 0))
    >>> tasks = [Task(id="T1", skills=("driving", "camera"), target=(10, 10)),
    ...          Task(id="T2", robots=2, skills=("driving",), target=(0, 10))]
    >>> rates = success_rate_matrix([r1, r2], tasks, expert_tables(),
    ...                             np.array([[4.0, 8.0], [4.0, np.inf]]))
    >>> rates.round(6).tolist()
    [[0.476047, 0.499008], [0.009301, 0.0]]
    """
    travel = np.asarray(travel_seconds, dtype=np.float64)
    if travel.shape != (len(robots), len(tasks)):
        raise ValueError(f"travel_seconds has shape {travel.shape}, expected "
                         f"{(len(robots), len(tasks))}")
    if np.isnan(travel).any():
        raise ValueError("travel_seconds contains NaN")
    skills = [s for t in tasks for s in t.skills]
    ev = robot_evidence(robots, tables, skills)
    d_idx = cost_bin(np.where(np.isinf(travel), 0.0, travel), tables.cost_bin_width,
                     tables.n_cost_bins)  # (R, T)
    rates = _rates(ev, tasks, tables, d_idx)
    rates[np.isinf(travel)] = 0.0  # no path: the robot cannot reach the task at all
    return rates


def _rates(ev: Evidence, tasks: Sequence[Task], tables: TableSet, d_idx: IntArray) -> FloatArray:
    """Evaluate num / den for every pair.

    gbar depends on a task only through its skill tuple and its G table, so it is computed once
    per distinct (skills, G, H) and folded with H into per-robot terms. Tasks are then sorted
    into contiguous blocks sharing those terms and their F table, so each pair costs two table
    look-ups and a few multiply-adds on broadcast columns.
    """
    n_r, n_t = d_idx.shape
    out = np.zeros((n_r, n_t))
    if n_t == 0 or n_r == 0:
        return out
    groups = _group_tasks(tasks, tables)
    terms = _robot_terms(ev, groups, n_r)
    order, keys, bounds = _blocks(groups.group)
    out[:, order] = _sorted_rates(ev, tables, terms, groups.fs, d_idx[:, order], keys, bounds)
    return out


@dataclass(frozen=True)
class _TaskGroups:
    """Tasks grouped by what their rates share: `group[t]` = (u, f), u indexing the distinct
    (skills, G, H) combinations (`skills`, `gs`, `hs`) and f the distinct F tables (`fs`)."""

    skills: list[tuple[str, ...]]
    gs: list[FloatArray]
    hs: list[FloatArray]
    fs: list[FloatArray]
    group: IntArray


def _group_tasks(tasks: Sequence[Task], tables: TableSet) -> _TaskGroups:
    """Number the distinct (skills, G, H) combinations and F tables, by object identity."""
    combos: dict[tuple[tuple[str, ...], int, int], int] = {}
    fids: dict[int, int] = {}
    skills: list[tuple[str, ...]] = []
    gs: list[FloatArray] = []
    hs: list[FloatArray] = []
    fs: list[FloatArray] = []
    group = np.empty((len(tasks), 2), dtype=np.int64)
    for t, task in enumerate(tasks):
        g = tables.g_for(task.id, len(task.skills))
        h = tables.h_for(task.id)
        f = tables.f_for(task.id)
        key = (task.skills, id(g), id(h))
        if key not in combos:
            combos[key] = len(combos)
            skills.append(task.skills)
            gs.append(g)
            hs.append(h)
        if id(f) not in fids:
            fids[id(f)] = len(fids)
            fs.append(f)
        group[t] = combos[key], fids[id(f)]
    return _TaskGroups(skills, gs, hs, fs, group)


def _robot_terms(ev: Evidence, groups: _TaskGroups,
                 n_r: int) -> tuple[FloatArray, FloatArray]:
    """Per combination u and robot r, gbar folded with H: the F-weighted sums' coefficients.

    a_yes[u, F, r] = sum_G gbar(C=Y, G) P(H=Y|C=Y,F,G) and
    a_all[u, C, F, r] = sum_G gbar(C, G) sum_H P(H|C,F,G).
    """
    col = {s: j for j, s in enumerate(ev.skills)}
    n_u = len(groups.skills)
    a_yes = np.empty((n_u, 2, n_r))                                 # [u, F, r]
    a_all = np.empty((n_u, 2, 2, n_r))                              # [u, C, F, r]
    for u, skills in enumerate(groups.skills):
        gbar = _gbar(ev.p_good[:, [col[s] for s in skills]], groups.gs[u])  # (R, C, G)
        h = groups.hs[u]
        a_yes[u] = _dot(gbar[:, 0, :], h[0, :, :, 0]).T
        hsum = h.sum(axis=-1)                                       # (C, F, G)
        a_all[u, 0] = _dot(gbar[:, 0, :], hsum[0]).T
        a_all[u, 1] = _dot(gbar[:, 1, :], hsum[1]).T
    return a_yes, a_all


def _blocks(group: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """The task order that makes equal groups contiguous, the groups in that order, and the
    block boundaries (block i is columns bounds[i]:bounds[i + 1] of the sorted tasks)."""
    order = np.lexsort((group[:, 1], group[:, 0]))
    keys = group[order]
    cuts = np.flatnonzero(np.any(np.diff(keys, axis=0) != 0, axis=1)) + 1
    bounds = np.concatenate(([0], cuts, [len(group)]))
    return order, keys, bounds


def _sorted_rates(ev: Evidence, tables: TableSet, terms: tuple[FloatArray, FloatArray],
                  fs: list[FloatArray], d_sorted: IntArray, keys: IntArray,
                  bounds: IntArray) -> FloatArray:
    """num / den for the tasks in sorted order, one block of shared tables at a time."""
    a_yes, a_all = terms
    pc = tables.c[ev.a, ev.b]                                      # (R, C)
    d_const = bool(np.all(tables.d == tables.d[0, 0]))
    e_col = ev.e[:, None]
    out_sorted = np.empty(d_sorted.shape)
    for lo, hi in itertools.pairwise(bounds.tolist()):
        u, fi = int(keys[lo, 0]), int(keys[lo, 1])
        d = d_sorted[:, lo:hi]
        f_tab = fs[fi].reshape(-1, 2)
        flat = d * tables.n_battery_bins + e_col
        f_yes, f_no = np.take(f_tab[:, 0], flat), np.take(f_tab[:, 1], flat)
        w_yes, w_no = _c_weights(pc, tables.d, d, d_const)
        out_sorted[:, lo:hi] = _ratio(w_yes, w_no, f_yes, f_no, a_yes[u], a_all[u])
    return out_sorted


def _c_weights(pc: FloatArray, d_table: FloatArray, d: IntArray,
               d_const: bool) -> tuple[FloatArray | float, FloatArray | float]:
    """P(C|A,B) P(D|C) for C = Yes and No; P(D|C) is not looked up when it is constant."""
    if d_const:
        return pc[:, 0, None] * d_table[0, 0], pc[:, 1, None] * d_table[0, 0]
    return pc[:, 0, None] * np.take(d_table[0], d), pc[:, 1, None] * np.take(d_table[1], d)


def _ratio(w_yes: FloatArray | float, w_no: FloatArray | float, f_yes: FloatArray,
           f_no: FloatArray, ay: FloatArray, aa: FloatArray) -> FloatArray:
    """num / den of one block of tasks (0 where den is 0)."""
    inner_yes = f_yes * ay[0, :, None] + f_no * ay[1, :, None]
    all_yes = f_yes * aa[0, 0, :, None] + f_no * aa[0, 1, :, None]
    all_no = f_yes * aa[1, 0, :, None] + f_no * aa[1, 1, :, None]
    num = w_yes * inner_yes
    den = w_yes * all_yes + w_no * all_no
    block = np.zeros_like(num)
    np.divide(num, den, out=block, where=den > 0)
    return block


class RateMemo:
    """One robot's success rates remembered by what each depends on, for bids made again and
    again (every MRTA process, every re-allocation check) from states that differ little.

    A pair's rate is a function of the robot's A, B and battery bin, P(K=Good) of the task's
    skills (`_skill_good`), the task's skills and its G, H and F tables, and the bin of its cost
    D (infinite: 0), nothing else; and `_rates` computes each pair from its own column alone,
    so a task's rate does not depend on the tasks computed with it. A new (robot evidence,
    task) keeps what all its cost bins share, and each bin's rate once it is asked for (a
    robot driving into the next bin still hits), by `_bin_terms` and `_one_bin`, the query's
    operations on plain floats, so the memo returns the very floats `success_rate_matrix`
    gives (tests/core/test_inference.py compares the two bit for bit over many random
    states).

    >>> from bnmrta.core.tables import expert_tables
    >>> memo = RateMemo(expert_tables())
    >>> r = Robot(id="R1", skills=("driving", "camera"), battery=3.3, position=(0, 0))
    >>> t = Task(id="T1", skills=("driving", "camera"), target=(10, 10))
    >>> a = memo.row(r, [t], np.array([4.0]))
    >>> b = memo.row(r, [t], np.array([9.5]))      # another cost bin: remembered too
    >>> b.tolist() == success_rate_matrix([r], [t], expert_tables(), np.array([[9.5]]))[0].tolist()
    True
    >>> memo.hits, memo.misses
    (1, 1)
    """

    def __init__(self, tables: TableSet, max_entries: int = 4096) -> None:
        self.tables = tables
        self.max_entries = max_entries
        self.hits = 0
        self.misses = 0
        #: by (robot's A, B, battery bin; task; P(K=Good) of its skills): what every cost bin's
        #: rate shares (`_bin_terms`) and the rates of the bins asked for so far (None: not yet)
        self._rows: dict[tuple[object, ...], tuple[_BinTerms, list[float | None]]] = {}
        #: C's and D's tables as plain floats (what every new row reads of them)
        self._consts = _table_consts(tables)
        self._tasks: dict[tuple[str, tuple[str, ...]], tuple[object, ...]] = {}
        self._k: dict[str, tuple[float, float, float, float]] = {}     # `_k_rows` by skill
        self._plain: dict[tuple[str, tuple[str, ...]], _PlainTables] = {}
        # the tables a key names by identity stay alive as long as the key (no id reused)
        self._kept: list[FloatArray] = []

    def row(self, robot: Robot, tasks: Sequence[Task], travel: FloatArray) -> FloatArray:
        """`success_rate_matrix([robot], tasks, tables, travel[None, :])[0]`, remembered."""
        travel = np.asarray(travel, dtype=np.float64)
        if travel.shape != (len(tasks),):
            raise ValueError(f"travel has shape {travel.shape}, expected {(len(tasks),)}")
        costs = travel.tolist()
        good: dict[str, float] = {}
        for task in tasks:
            for s in task.skills:
                if s not in good:
                    rows = self._k.get(s)
                    if rows is None:
                        rows = self._k[s] = _k_rows(self.tables, s)
                    good[s] = _skill_good(robot, s, rows)
        if any(math.isnan(c) for c in costs) or any(
                p == 0.0 and math.copysign(1.0, p) < 0.0 for p in good.values()):
            # NaN is refused, and a -0.0 condition keeps its own zero's sign: computed afresh
            fresh: FloatArray = success_rate_matrix([robot], tasks, self.tables,
                                                    travel[None, :])[0]
            return fresh
        ts = self.tables
        who = (robot.a_state, _b_state(robot), battery_bin_of(robot.battery, ts.battery_edges))
        keys: list[tuple[object, ...]] = [
            (who, self._task_key(task), tuple(good[s] for s in task.skills)) for task in tasks]
        missing = {k: task for k, task in zip(keys, tasks, strict=True) if k not in self._rows}
        if missing and len(self._rows) + len(missing) > self.max_entries:
            self._rows.clear()          # full: start again, with every key of this row
            missing = dict(zip(keys, tasks, strict=True))
        self.misses += len(missing)
        self.hits += len(tasks) - len(missing)
        if missing:
            self._fill(who, good, missing)
        width, n_bins = ts.cost_bin_width, ts.n_cost_bins
        out: list[float] = []
        for k, c in zip(keys, costs, strict=True):
            if math.isinf(c):
                out.append(0.0)
                continue
            terms, bins = self._rows[k]
            d = cost_bin_of(c, width, n_bins)
            v = bins[d]
            if v is None:
                v = bins[d] = _one_bin(terms, d)
            out.append(v)
        return np.array(out, dtype=np.float64)

    def _fill(self, who: tuple[int, int, int], good: dict[str, float],
              missing: dict[tuple[object, ...], Task]) -> None:
        """What every cost bin's rate shares, of the missing (evidence, task) pairs
        (`_bin_terms`); each bin's rate is computed when first asked for (`_one_bin`: a check
        or a bid asks for one bin of a pair, and the next few mostly for the same one)."""
        n_bins = self.tables.n_cost_bins
        for k, t in missing.items():
            self._rows[k] = (_bin_terms(self.tables, who, tuple(good[s] for s in t.skills),
                                        self._plain_tables(t), self._consts),
                             [None] * n_bins)

    def _plain_tables(self, task: Task) -> _PlainTables:
        """The task's G, H and F tables as nested lists of floats (`_bin_terms`' input)."""
        tk = (task.id, task.skills)
        got = self._plain.get(tk)
        if got is None:
            ts, k = self.tables, len(task.skills)
            g = ts.g_for(task.id, k).reshape(2, 2**k, 2).tolist()
            got = self._plain[tk] = (g, ts.h_for(task.id).tolist(),
                                     ts.f_for(task.id).reshape(-1, 2).tolist())
        return got

    def _task_key(self, task: Task) -> tuple[object, ...]:
        """What a task's rates depend on of the task: its skills, G, H and F (by identity)."""
        tk = (task.id, task.skills)
        key = self._tasks.get(tk)
        if key is None:
            g = self.tables.g_for(task.id, len(task.skills))
            h = self.tables.h_for(task.id)
            f = self.tables.f_for(task.id)
            self._kept += [g, h, f]
            key = self._tasks[tk] = (task.skills, id(g), id(h), id(f))
        return key


#: a task's G (as [C][K][G]), H ([C][F][G][H]) and F ([D * E][F]) tables as nested lists
_PlainTables = tuple[list[list[list[float]]], list[list[list[list[float]]]], list[list[float]]]


#: C's table ([A][B][C]), D's ([C][D]) and whether D's is one constant, as plain floats
_TableConsts = tuple[list[list[list[float]]], list[list[float]], bool]
#: what every cost bin's rate of one (robot evidence, task) shares: F's rows, the two sums
#: over F's states (`ay`, `aa`), P(C | A, B), D's table and whether it is constant, and the
#: battery bin with the number of them
_BinTerms = tuple[list[list[float]], list[float], list[list[float]], list[float],
                  list[list[float]], bool, int, int]


def _table_consts(ts: TableSet) -> _TableConsts:
    """C's and D's tables of `ts` as plain floats (the same doubles as `tolist` of a row)."""
    return ts.c.tolist(), ts.d.tolist(), bool(np.all(ts.d == ts.d[0, 0]))


def _bin_terms(ts: TableSet, who: tuple[int, int, int], pg: tuple[float, ...],
               tables: _PlainTables, consts: _TableConsts) -> _BinTerms:
    """What one robot's rate for one task shares across the cost bins, in plain floats
    (`_one_bin` gives a bin's rate from it): `_gbar`, `_robot_terms`, `_c_weights` and
    `_ratio` operation for operation on the same doubles in the same order (numpy's
    elementwise operations round like Python's; its products over the skills and its sums in
    `_gbar`, over a strided product, run left to right from 1 and from 0), so the very floats
    `_rates` gives (tests/core/test_inference.py, bit for bit)."""
    g, h, f = tables
    a, b, e = who
    conf = []
    for state in itertools.product((0, 1), repeat=len(pg)):
        acc = 1.0
        for s, p in zip(state, pg, strict=True):
            acc *= p if s == 0 else 1.0 - p
        conf.append(acc)
    gbar = [[0.0, 0.0], [0.0, 0.0]]
    for cc in (0, 1):
        for gg in (0, 1):
            acc = 0.0
            for kk, c in enumerate(conf):
                acc += c * g[cc][kk][gg]
            gbar[cc][gg] = acc
    ay = [gbar[0][0] * h[0][fi][0][0] + gbar[0][1] * h[0][fi][1][0] for fi in (0, 1)]
    aa = [[gbar[cc][0] * (h[cc][fi][0][0] + h[cc][fi][0][1])
           + gbar[cc][1] * (h[cc][fi][1][0] + h[cc][fi][1][1]) for fi in (0, 1)]
          for cc in (0, 1)]
    c_tab, d_tab, d_const = consts
    return f, ay, aa, c_tab[a][b], d_tab, d_const, ts.n_battery_bins, e


def _one_bin(terms: _BinTerms, d: int) -> float:
    """The rate in cost bin `d` from what its (evidence, task) shares (`_bin_terms`)."""
    f, ay, aa, pc, d_tab, d_const, n_e, e = terms
    f_yes, f_no = f[d * n_e + e]
    if d_const:
        w_yes, w_no = pc[0] * d_tab[0][0], pc[1] * d_tab[0][0]
    else:
        w_yes, w_no = pc[0] * d_tab[0][d], pc[1] * d_tab[1][d]
    inner_yes = f_yes * ay[0] + f_no * ay[1]
    all_yes = f_yes * aa[0][0] + f_no * aa[0][1]
    all_no = f_yes * aa[1][0] + f_no * aa[1][1]
    num = w_yes * inner_yes
    den = w_yes * all_yes + w_no * all_no
    return num / den if den > 0 else 0.0
