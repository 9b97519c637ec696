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
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bnmrta.core.domain import Robot, RobotType, Task
from bnmrta.core.tables import FloatArray, TableSet, battery_bin, cost_bin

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
    fail_row = tables.k_failed
    for j, s in enumerate(skills):
        k = tables.k_for(s)
        for i, r in enumerate(robots):
            if s in r.skills:
                has[i, j] = True
                if r.skill_failed(s):
                    p_good[i, j] = fail_row[0, 0]
                else:
                    p_good[i, j] = r.skill_condition.get(s, k[0, 0])
            else:
                p_good[i, j] = fail_row[1, 0] if r.skill_failed(s) else k[1, 0]
    return Evidence(
        a=np.array([r.a_state for r in robots], dtype=np.int64),
        b=np.array([0 if r.type is RobotType.ST else 1 for r in robots], dtype=np.int64),
        e=battery_bin(np.array([r.battery for r in robots], dtype=np.float64),
                      tables.battery_edges),
        skills=skills,
        p_good=p_good,
        has=has,
    )


def condition_states(k: int) -> NDArray[np.int64]:
    """All 2^k skill-condition states (0 = Good), in the C-order of a G table's K axes."""
    return np.array(list(itertools.product((0, 1), repeat=k)), dtype=np.int64).reshape(-1, k)


def _gbar(p_good: FloatArray, g: FloatArray) -> FloatArray:
    """gbar[..., c, G] = sum_K prod_i P(K_i) P(G | c, K), for p_good of shape (..., k)."""
    k = p_good.shape[-1]
    states = condition_states(k)                                   # (2^k, k)
    p = np.where(states == 0, p_good[..., None, :], 1.0 - p_good[..., None, :])
    conf = p.prod(axis=-1)                                         # (..., 2^k)
    gflat = g.reshape(2, 2**k, 2)                                  # (C, K..., G)
    out: FloatArray = np.einsum("...q,cqg->...cg", conf, gflat)
    return out


def success_rate_matrix(robots: Sequence[Robot], tasks: Sequence[Task], tables: TableSet,
                        travel_seconds: FloatArray) -> FloatArray:
    """The R x T matrix of success rates; `travel_seconds[r, t]` is robot r's cost for task t."""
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
    n_r, n_t = d_idx.shape
    out = np.empty((n_r, n_t))
    if n_t == 0 or n_r == 0:
        return out
    pc = tables.c[ev.a, ev.b]                                      # (R, C)
    col = {s: j for j, s in enumerate(ev.skills)}
    groups: dict[tuple[int, int], list[int]] = {}
    for t, task in enumerate(tasks):
        g = tables.g_for(task.id, len(task.skills))
        groups.setdefault((len(task.skills), id(g)), []).append(t)
    for (k, _), idx in groups.items():
        tidx = np.array(idx)
        g = tables.g_for(tasks[idx[0]].id, k)
        sk = np.array([[col[s] for s in tasks[t].skills] for t in idx])  # (Tg, k)
        gbar = _gbar(ev.p_good[:, sk], g)                          # (R, Tg, C, G)
        f_tab = np.stack([tables.f_for(tasks[t].id) for t in idx])  # (Tg, D, E, F)
        h_tab = np.stack([tables.h_for(tasks[t].id) for t in idx])  # (Tg, C, F, G, H)
        d = d_idx[:, tidx]                                          # (R, Tg)
        f = f_tab[np.arange(len(idx))[None, :], d, ev.e[:, None]]  # (R, Tg, F)
        pd = tables.d[:, d]                                         # (C, R, Tg)
        inner_yes = np.einsum("rtf,rtg,tfg->rt", f, gbar[:, :, 0, :], h_tab[:, 0, :, :, 0])
        hsum = h_tab.sum(axis=-1)                                   # (Tg, C, F, G)
        inner_all = np.einsum("rtf,rtcg,tcfg->rtc", f, gbar, hsum)
        w_yes = pc[:, None, 0] * pd[0]
        w_no = pc[:, None, 1] * pd[1]
        num = w_yes * inner_yes
        den = w_yes * inner_all[..., 0] + w_no * inner_all[..., 1]
        with np.errstate(invalid="ignore", divide="ignore"):
            out[:, tidx] = np.where(den > 0, num / den, 0.0)
    return out
