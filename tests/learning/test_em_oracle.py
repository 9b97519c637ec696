"""The E-step and one EM iteration against independent references: brute-force enumeration of
the full joint on random small networks with randomly missing cells, and pyAgrum's EM where it
can be configured identically (one task, every table learned, no clamp)."""

from __future__ import annotations

import csv
import itertools
from pathlib import Path

import numpy as np
import pytest

from bnmrta.learning import EMLearner, Sharing, expected_counts, hidden_posteriors
from bnmrta.learning.em import log_likelihood

from ._oracle import Brute, Case, brute_force, normalise, random_case, state_of

SEEDS = [0, 1, 2, 3, 4, 5]


@pytest.mark.parametrize("seed", SEEDS)
def test_expected_counts_equal_brute_force(seed: int) -> None:
    case = random_case(seed, n_tasks=3, nd=3 + seed % 2, ne=2 + seed % 2)
    ours = expected_counts(case.records, case.tasks, case.tables, case.priors)
    total_ll = 0.0
    for t in case.tasks:
        ref = brute_force(case, t)
        if t not in ours:
            assert ref.posteriors == []
            continue
        total_ll += ref.log_likelihood
        for fam in ("c", "d", "f", "g", "h", "k"):
            np.testing.assert_allclose(getattr(ours[t], fam), ref.counts[fam], rtol=1e-10,
                                       atol=1e-12, err_msg=f"{t} {fam}")
        assert ours[t].log_likelihood == pytest.approx(ref.log_likelihood, rel=1e-12)
        assert ours[t].n_records == len(ref.posteriors)
    ll = log_likelihood(case.records, case.tasks, case.tables, case.priors)
    assert ll == pytest.approx(total_ll, rel=1e-12)


@pytest.mark.parametrize("seed", SEEDS[:3])
def test_posteriors_equal_brute_force(seed: int) -> None:
    case = random_case(seed, n_tasks=2)
    ours = hidden_posteriors(case.records, case.tasks, case.tables, case.priors)
    for t in case.tasks:
        ref = brute_force(case, t).posteriors
        mine = [p for p, r in zip(ours, case.records, strict=True) if r.task == t]
        assert len(mine) == len(ref)
        for a, b in zip(mine, ref, strict=True):
            assert a.keys() == b.keys()
            for key in a:
                np.testing.assert_allclose(a[key], b[key], rtol=1e-10, atol=1e-13)


def pooled(refs: dict[str, Brute], fam: str, members: list[str]) -> np.ndarray:
    total: np.ndarray = sum(refs[t].counts[fam] for t in members)  # type: ignore[assignment]
    return total


@pytest.mark.parametrize("seed", SEEDS[:4])
def test_one_iteration_with_sharing_equals_brute_force(seed: int) -> None:
    """The thesis's sharing (F per task, G per number of skills, H by all) and a grouping."""
    case = random_case(seed, n_tasks=4, n_records=80)
    tids = [t for t in case.tasks if any(r.task == t for r in case.records)]
    refs = {t: brute_force(case, t) for t in tids}
    em = EMLearner(case.tables, priors=case.priors, max_iter=1, tol=None).fit(
        case.records, case.tasks)
    ts = em.tables_
    for t in tids:
        np.testing.assert_allclose(ts.f[t], normalise(refs[t].counts["f"]),
                                   rtol=1e-10, atol=1e-14)
        k = len(case.tasks[t])
        same_k = [u for u in tids if len(case.tasks[u]) == k]
        np.testing.assert_allclose(ts.g[f"k={k}"], normalise(pooled(refs, "g", same_k)),
                                   rtol=1e-10, atol=1e-14)
        assert t not in ts.g and t not in ts.h  # the narrower initial scopes are gone
    np.testing.assert_allclose(ts.h["*"], normalise(pooled(refs, "h", tids)), rtol=1e-10)
    assert np.array_equal(ts.c, case.tables.c) and np.array_equal(ts.k["*"], case.tables.k["*"])

    groups = {tids[0]: "x", tids[-1]: "x"} if len(tids) > 1 else {tids[0]: "x"}
    em2 = EMLearner(case.tables, priors=case.priors, max_iter=1, tol=None,
                    sharing=Sharing(f=groups, g="fixed", h="task", c="all", d="all",
                                    k="skill")).fit(case.records, case.tasks)
    ts2 = em2.tables_
    grouped = normalise(pooled(refs, "f", sorted(set(groups))))
    for t in groups:
        np.testing.assert_allclose(ts2.f[t], grouped, rtol=1e-10)
    for t in tids:
        np.testing.assert_allclose(ts2.h[t], normalise(refs[t].counts["h"]),
                                   rtol=1e-10)
        assert np.array_equal(ts2.g_for(t, len(case.tasks[t])),
                              case.tables.g_for(t, len(case.tasks[t])))
    np.testing.assert_allclose(ts2.c, normalise(pooled(refs, "c", tids)), rtol=1e-10)
    np.testing.assert_allclose(ts2.d, pooled(refs, "d", tids) / pooled(refs, "d", tids).sum(
        axis=-1, keepdims=True), rtol=1e-10)
    per_skill: dict[str, np.ndarray] = {}
    for t in tids:
        for i, s in enumerate(case.tasks[t]):
            per_skill[s] = per_skill.get(s, 0) + refs[t].counts["k"][i]
    for s, cnt in per_skill.items():
        np.testing.assert_allclose(ts2.k[s], normalise(cnt), rtol=1e-10, err_msg=s)


@pytest.mark.parametrize("seed", SEEDS[:3])
def test_log_likelihood_never_decreases(seed: int) -> None:
    """EM's guarantee, for initial tables that already obey the sharing (otherwise the first
    update, which ties them, may lower it; from then on it holds too)."""
    case = random_case(seed, n_tasks=3, n_records=120, p_missing=0.3)
    ts = case.tables
    tied = ts.with_tables(g={f"k={len(sk)}": ts.g_for(t, len(sk)) for t, sk in case.tasks.items()},
                          h={"*": ts.h["*"]})
    for init, sharing, start in ((ts, Sharing.everything(), 0), (tied, Sharing(), 0),
                                 (ts, Sharing(), 1)):
        em = EMLearner(init, priors=case.priors, sharing=sharing, max_iter=40,
                       tol=None).fit(case.records, case.tasks)
        ll = np.asarray(em.log_likelihood_)[start:]
        assert len(ll) == 41 - start
        assert np.all(np.diff(ll) >= -1e-9 * np.abs(ll[:-1])), sharing
        assert ll[-1] > ll[0] + 1.0


# --------------------------------------------------------------------------- pyAgrum
def agrum_em_one_iteration(case: Case, task: str, tmp: Path) -> dict[str, np.ndarray]:
    gum = pytest.importorskip("pyagrum")
    ts, pr, skills = case.tables, case.priors, case.tasks[task]
    k = len(skills)
    nd, ne = ts.n_cost_bins, ts.n_battery_bins
    card = {"A": 4, "B": 2, "C": 2, "D": nd, "E": ne, "F": 2, "G": 2, "H": 2,
            **{f"J{i}": 2 for i in range(k)}, **{f"K{i}": 2 for i in range(k)}}
    parents = {"A": [], "B": [], "C": ["A", "B"], "D": ["C"], "E": [], "F": ["D", "E"],
               "G": ["C", *[f"K{i}" for i in range(k)]], "H": ["C", "F", "G"],
               **{f"J{i}": [] for i in range(k)}, **{f"K{i}": [f"J{i}"] for i in range(k)}}
    tables = {"A": np.asarray(pr.a), "B": np.asarray(pr.b), "C": ts.c, "D": ts.d,
              "E": pr.e_vector(ne), "F": ts.f_for(task), "G": ts.g_for(task, k),
              "H": ts.h_for(task)}
    for i, s in enumerate(skills):
        tables[f"J{i}"] = np.array([pr.skill(s), 1 - pr.skill(s)])
        tables[f"K{i}"] = ts.k_for(s)
    bn = gum.BayesNet(task)
    for v, n in card.items():
        bn.add(gum.LabelizedVariable(v, v, [str(i) for i in range(n)]))
    for v, ps in parents.items():
        for p in ps:
            bn.addArc(p, v)
    for v, arr in tables.items():
        order = [*parents[v], v]
        for idx in itertools.product(*[range(card[x]) for x in order]):
            bn.cpt(v)[dict(zip(order, (int(i) for i in idx), strict=True))] = float(arr[idx])
    path = tmp / f"{task}.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(card))
        for r in case.records:
            if r.task != task:
                continue
            row = []
            for v in card:
                st = None if v in ("F", "G") or v.startswith("K") else state_of(r, v, ts, skills)
                row.append("?" if st is None else str(st))
            w.writerow(row)
    learner = gum.BNLearner(str(path), bn, ["?"])
    learner.useEM(1e-12, 0.0)          # no random perturbation of the initial tables
    learner.EMsetMaxIter(1)
    learned = learner.learnParameters(bn, False)
    assert learner.EMnbrIterations() == 1
    out = {}
    for v in ("C", "D", "F", "G", "H", *[f"K{i}" for i in range(k)]):
        order = [*parents[v], v]
        arr = np.zeros([card[x] for x in order])
        for idx in itertools.product(*[range(card[x]) for x in order]):
            arr[idx] = learned.cpt(v)[dict(zip(order, (int(i) for i in idx), strict=True))]
        out[v] = arr
    return out


@pytest.mark.parametrize("seed", [10, 11, 12])
def test_one_iteration_equals_pyagrum_em(seed: int, tmp_path: Path) -> None:
    case = random_case(seed, n_tasks=1, n_records=150, p_missing=0.2, nd=3, ne=2)
    (task,) = case.tasks
    ref = agrum_em_one_iteration(case, task, tmp_path)
    em = EMLearner(case.tables, priors=case.priors, sharing=Sharing.everything(), max_iter=1,
                   tol=None, clamp=0.0).fit(case.records, case.tasks)
    ts = em.tables_
    np.testing.assert_allclose(ts.c, ref["C"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ts.d, ref["D"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ts.f[task], ref["F"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ts.g[task], ref["G"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ts.h[task], ref["H"], rtol=1e-9, atol=1e-12)
    for i, s in enumerate(case.tasks[task]):
        np.testing.assert_allclose(ts.k[s], ref[f"K{i}"], rtol=1e-9, atol=1e-12, err_msg=s)
    assert not np.allclose(ts.h[task], case.tables.h_for(task))  # it did learn something
