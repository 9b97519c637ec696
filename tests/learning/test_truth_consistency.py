"""EM is consistent: on records drawn by the truth world's mechanism it recovers the truth tables.

The records come from `bnmrta.world.truth.draw_record`, the function the truth world draws each
attempt's outcome with (K from P(K | J), F from P(F | D, E), G from P(G | C=Yes, K), H from
P(H | C=Yes, F, G)), with D uniform over the 15 cost bins and E over the three battery bins.
Only what the records identify is learned, the rest held at the truth: a record shows H but
neither F nor G, so F and the H table are not identifiable together (scaling one and the other
leaves every P(H | D, E, J) unchanged).

- F per task, everything else fixed. The likelihood factorises over the (D, E) cells and is
  linear in the cell's f: P(H=Yes | cell) = b + f (a - b), with a, b the known P(H=Yes | F=Yes),
  P(H=Yes | F=No). So EM's f is (h - b) / (a - b), h the cell's share of successes, whose
  standard error is sqrt(p (1 - p) / n_cell) / (a - b). Tolerance: 4.5 standard errors per
  cell (90 cells; a correct learner misses one with probability about 6e-4).
- H, with F, G and K fixed, from records where some robots lack a skill (P(G) differs between
  them, which is what makes the four entries P(H=Yes | C=Yes, F, G) identifiable). Tolerance:
  4.5 standard errors from the observed information of those four entries at the truth.

n = 36,000 records per task for F (800 per cell), 60,000 in all for H. A larger run with its
printed errors: bench/truth_em.py.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from bnmrta.core.tables import TableSet, battery_bin, binary, cost_bin, expert_tables
from bnmrta.learning.em import EMLearner, Sharing
from bnmrta.learning.records import Record
from bnmrta.world.truth import draw_record

TASKS = {"T1": ("driving", "camera", "sensor"), "T2": ("driving", "arm")}
K_SE = 4.5


def truth_tables() -> TableSet:
    """The expert tables with another F per task (logistic in the cost and battery bins)."""
    base = expert_tables()
    d = np.arange(base.n_cost_bins)[:, None]
    e = np.arange(base.n_battery_bins)[None, :]
    f1 = 1.0 / (1.0 + np.exp(-(2.0 - 0.28 * d + 0.7 * e)))
    f2 = 1.0 / (1.0 + np.exp(-(1.2 - 0.18 * d + 0.9 * e)))
    return base.with_tables(name="truth", f={"*": base.f["*"], "T1": binary(f1),
                                             "T2": binary(f2)})


def records(tables: TableSet, n: int, seed: int, p_lack: float = 0.0) -> list[Record]:
    """n records per task, a robot lacking each skill with probability `p_lack`."""
    rng = np.random.default_rng(seed)
    out = []
    for tid, skills in TASKS.items():
        for _ in range(n):
            d = float(rng.uniform(0.0, 3.0 * tables.n_cost_bins))
            e = float(rng.uniform(2.0, 5.0))
            has = [bool(x) for x in rng.random(len(skills)) >= p_lack]
            _, _, _, h = draw_record(tables, tid, skills, has, d, e, rng)
            out.append(Record(task=tid, a=0, b="ST", c=True, d=d, e=e, h=h,
                              skills=dict(zip(skills, has, strict=True))))
    return out


def p_h_given_f(tables: TableSet, tid: str) -> tuple[float, float]:
    """(a, b): P(H=Yes | C=Yes, F=Yes) and P(H=Yes | C=Yes, F=No) for a robot with every skill."""
    skills = TASKS[tid]
    g, h = tables.g_for(tid, len(skills)), tables.h_for(tid)
    p_g = 0.0
    for ks in itertools.product((0, 1), repeat=len(skills)):
        w = np.prod([tables.k_for(s)[0, k] for s, k in zip(skills, ks, strict=True)])
        p_g += w * g[(0, *ks, 0)]
    a = p_g * h[0, 0, 0, 0] + (1 - p_g) * h[0, 0, 1, 0]
    b = p_g * h[0, 1, 0, 0] + (1 - p_g) * h[0, 1, 1, 0]
    return float(a), float(b)


def p_good_g(tables: TableSet, tid: str, has: dict[str, bool | None]) -> float:
    """P(G=Yes | C=Yes, J) of a record: the K states summed out."""
    skills = TASKS[tid]
    g = tables.g_for(tid, len(skills))
    out = 0.0
    for ks in itertools.product((0, 1), repeat=len(skills)):
        w = np.prod([tables.k_for(s)[0 if has[s] else 1, k]
                     for s, k in zip(skills, ks, strict=True)])
        out += w * g[(0, *ks, 0)]
    return float(out)


def observed_information(tables: TableSet, recs: list[Record]) -> np.ndarray:
    """The observed information of the four entries theta = P(H=Yes | C=Yes, F, G) (order
    FG = YY, YN, NY, NN). A record's probability is linear in them, P = w . theta for H=Yes
    and w . (1 - theta) for H=No, with w = P(F, G | D, E, J); so the information is
    sum w w^T / P^2. Computed here from the tables directly, not with EM's code."""
    info = np.zeros((4, 4))
    theta = tables.h["*"][0, :, :, 0].ravel()
    for r in recs:
        assert r.d is not None and r.e is not None
        d = int(cost_bin(r.d, tables.cost_bin_width, tables.n_cost_bins))
        e = int(battery_bin(r.e, tables.battery_edges))
        f = float(tables.f_for(r.task)[d, e, 0])
        g = p_good_g(tables, r.task, dict(r.skills))
        w = np.array([f * g, f * (1 - g), (1 - f) * g, (1 - f) * (1 - g)])
        p = float(w @ theta) if r.h else float(w @ (1 - theta))
        info += np.outer(w, w) / p**2
    return info


def test_em_recovers_the_truth_f_tables() -> None:
    truth = truth_tables()
    recs = records(truth, 36_000, seed=1)
    init = truth.with_tables(f={"*": truth.f["*"], "T1": truth.f["*"], "T2": truth.f["*"]})
    em = EMLearner(init, sharing=Sharing(f="task", g="fixed", h="fixed"), tol=1e-10,
                   max_iter=400).fit(recs, TASKS)
    for tid in TASKS:
        a, b = p_h_given_f(truth, tid)
        mine = [r for r in recs if r.task == tid]
        d = cost_bin(np.array([r.d for r in mine]), truth.cost_bin_width, truth.n_cost_bins)
        e = battery_bin(np.array([r.e for r in mine]), truth.battery_edges)
        h = np.array([r.h for r in mine], dtype=float)
        for i, j in itertools.product(range(truth.n_cost_bins), range(truth.n_battery_bins)):
            cell = (d == i) & (e == j)
            n = int(cell.sum())
            want = float(truth.f[tid][i, j, 0])
            p = b + want * (a - b)
            se = float(np.sqrt(p * (1 - p) / n)) / (a - b)
            got = float(em.tables_.f[tid][i, j, 0])
            assert n > 600
            assert abs(got - want) <= K_SE * se, (tid, i, j, got, want, se)
            # EM found the cell's maximum-likelihood value (clipped to a probability)
            assert got == pytest.approx(min(max((h[cell].mean() - b) / (a - b), 0.0), 1.0),
                                        abs=2e-3)


def test_em_recovers_the_truth_h_table() -> None:
    truth = truth_tables()
    recs = records(truth, 30_000, seed=2, p_lack=0.25)
    start = truth.h["*"].copy()
    start[0, :, :, 0] = [[0.6, 0.2], [0.2, 0.1]]
    start[0, :, :, 1] = 1.0 - start[0, :, :, 0]
    em = EMLearner(truth.with_tables(h={"*": start}),
                   sharing=Sharing(f="fixed", g="fixed", h="all"), tol=1e-10,
                   max_iter=2000).fit(recs, TASKS)
    want = truth.h["*"][0, :, :, 0].ravel()
    got = em.tables_.h["*"][0, :, :, 0].ravel()

    info = observed_information(truth, recs)
    se = np.sqrt(np.diag(np.linalg.inv(info)))
    assert np.all(se < 0.02)                     # informative enough to be a test
    assert np.all(np.abs(got - want) <= K_SE * se), (got, want, se)
