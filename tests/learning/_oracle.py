"""Independent references for the EM tests: random small networks and records, and the expected
counts by brute-force enumeration of the full joint distribution (no message passing)."""

from __future__ import annotations

import itertools
import string
from dataclasses import dataclass

import numpy as np

from bnmrta.core.tables import TableSet, battery_bin, cost_bin, expert_tables
from bnmrta.learning import Priors, Record

SKILL_POOL = ("driving", "camera", "arm", "sensor")


def random_cpt(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    x = rng.uniform(0.05, 1.0, size=shape)
    out: np.ndarray = x / x.sum(axis=-1, keepdims=True)
    return out


@dataclass
class Case:
    tables: TableSet
    priors: Priors
    tasks: dict[str, tuple[str, ...]]
    records: list[Record]


def random_case(seed: int, *, n_tasks: int = 2, n_records: int = 60, p_missing: float = 0.25,
                nd: int = 3, ne: int = 2) -> Case:
    """Tasks of 1-3 skills with their own F, G and H (some shared), random tables, and records
    whose every observed node is blank with probability `p_missing`."""
    rng = np.random.default_rng(seed)
    edges = tuple(float(x) for x in np.linspace(2.0, 5.0, ne + 1))
    tasks: dict[str, tuple[str, ...]] = {}
    for i in range(n_tasks):
        k = int(rng.integers(1, 4))
        tasks[f"T{i + 1}"] = tuple(rng.choice(SKILL_POOL, size=k, replace=False).tolist())
    f = {"*": random_cpt(rng, (nd, ne, 2))}
    g = {}
    h = {"*": random_cpt(rng, (2, 2, 2, 2))}
    for i, (t, sk) in enumerate(tasks.items()):
        g[t] = random_cpt(rng, (2,) * (len(sk) + 2))
        if i % 2 == 0:
            f[t] = random_cpt(rng, (nd, ne, 2))
            h[t] = random_cpt(rng, (2, 2, 2, 2))
    k_tabs = {s: random_cpt(rng, (2, 2)) for s in ("*", *SKILL_POOL)}
    ts = expert_tables().with_tables(
        name=f"random-{seed}", c=random_cpt(rng, (4, 2, 2)), d=random_cpt(rng, (2, nd)), f=f,
        g=g, h=h, k=k_tabs, battery_edges=edges, g_rule=None)
    priors = Priors(a=tuple(random_cpt(rng, (4,)).tolist()),
                    b=tuple(random_cpt(rng, (2,)).tolist()),
                    e=tuple(random_cpt(rng, (ne,)).tolist()),
                    skills={s: float(rng.uniform(0.1, 0.9)) for s in SKILL_POOL})
    volts = [(a + b) / 2 for a, b in itertools.pairwise(edges)]
    records: list[Record] = []
    for _ in range(n_records):
        t = str(rng.choice(list(tasks)))

        def maybe(v: object) -> object:
            return None if rng.random() < p_missing else v

        records.append(Record(
            task=t, a=maybe(int(rng.integers(0, 5))),  # type: ignore[arg-type]
            b=maybe(str(rng.choice(["ST", "MT"]))),  # type: ignore[arg-type]
            c=maybe(bool(rng.integers(0, 2))),  # type: ignore[arg-type]
            d=maybe(float(rng.integers(0, nd)) * 3.0 + 1.5),  # type: ignore[arg-type]
            e=maybe(float(rng.choice(volts))),  # type: ignore[arg-type]
            h=maybe(bool(rng.integers(0, 2))),  # type: ignore[arg-type]
            skills={s: maybe(bool(rng.integers(0, 2))) for s in tasks[t]}))  # type: ignore[misc]
    return Case(ts, priors, tasks, records)


def state_of(r: Record, node: str, tables: TableSet, skills: tuple[str, ...]) -> int | None:
    """The record's state index of a node (None = unknown), as the networks index them."""
    if node == "A":
        return r.a_state
    if node == "B":
        return None if r.b is None else ("ST", "MT").index(r.b)
    if node in ("C", "H"):
        v = r.c if node == "C" else r.h
        return None if v is None else (0 if v else 1)
    if node == "D":
        return None if r.d is None else int(cost_bin(r.d, tables.cost_bin_width,
                                                     tables.n_cost_bins))
    if node == "E":
        return None if r.e is None else int(battery_bin(r.e, tables.battery_edges))
    i = int(node[1:])
    v = r.skills.get(skills[i])
    return None if v is None else (0 if v else 1)


@dataclass
class Brute:
    counts: dict[str, np.ndarray]   # family -> expected counts, axes as the tables
    posteriors: list[dict[str, np.ndarray]]
    log_likelihood: float


def brute_force(case: Case, task: str, tables: TableSet | None = None) -> Brute:
    """Enumerate the task network's full joint; condition on each record; sum the families."""
    ts = tables or case.tables
    skills = case.tasks[task]
    k = len(skills)
    pr = case.priors
    ne = ts.n_battery_bins
    J = [f"J{i}" for i in range(k)]
    K = [f"K{i}" for i in range(k)]
    names = ["A", "B", "C", "D", "E", "F", "G", "H", *J, *K]
    let = dict(zip(names, string.ascii_letters, strict=False))
    factors: list[tuple[str, np.ndarray]] = [
        ("A", np.asarray(pr.a)), ("B", np.asarray(pr.b)), ("ABC", ts.c), ("CD", ts.d),
        ("E", pr.e_vector(ne)), ("DEF", ts.f_for(task)),
        ("C" + "".join(K) + "G", ts.g_for(task, k)), ("CFGH", ts.h_for(task))]
    for i, s in enumerate(skills):
        factors.append((J[i], np.array([pr.skill(s), 1 - pr.skill(s)])))
        factors.append((J[i] + K[i], ts.k_for(s)))

    def subs(axes: str | list[str]) -> str:
        if isinstance(axes, str):
            axes_list: list[str] = []
            j = 0
            while j < len(axes):  # split "ABCJ0K1G" into node names
                if axes[j] in "JK":
                    axes_list.append(axes[j:j + 2])
                    j += 2
                else:
                    axes_list.append(axes[j])
                    j += 1
            axes = axes_list
        return "".join(let[a] for a in axes)

    spec = ",".join(subs(a) for a, _ in factors) + "->" + subs(names)
    joint = np.einsum(spec, *[f for _, f in factors])
    families = {"c": ["A", "B", "C"], "d": ["C", "D"], "f": ["D", "E", "F"],
                "g": ["C", *K, "G"], "h": ["C", "F", "G", "H"]}
    counts = {f: np.zeros([joint.shape[names.index(n)] for n in axes])
              for f, axes in families.items()}
    counts["k"] = np.zeros((k, 2, 2))
    ll = 0.0
    posts: list[dict[str, np.ndarray]] = []
    for r in case.records:
        if r.task != task:
            continue
        idx: list[object] = []
        for n in names:
            st = state_of(r, n[0] if n[0] not in "JK" else n, ts, skills) \
                if n in ("A", "B", "C", "D", "E", "H", *J) else None
            idx.append(slice(None) if st is None else slice(st, st + 1))
        cond = joint[tuple(idx)]
        z = cond.sum()
        obs_e = state_of(r, "E", ts, skills)
        obs_d = state_of(r, "D", ts, skills)
        obs_c = state_of(r, "C", ts, skills)
        ll += np.log(z)
        if obs_e is not None:
            ll -= np.log(pr.e_vector(ne)[obs_e])
        if obs_d is not None and obs_c is not None:
            ll -= np.log(ts.d[obs_c, obs_d])
        full = np.zeros_like(joint)
        full[tuple(idx)] = cond / z      # the posterior over every node, embedded
        for fam, axes in families.items():
            other = tuple(i for i, n in enumerate(names) if n not in axes)
            m = full.sum(axis=other)
            order = [n for n in names if n in axes]
            counts[fam] += np.transpose(m, [order.index(a) for a in axes])
        for i in range(k):
            other = tuple(j for j, n in enumerate(names) if n not in (J[i], K[i]))
            counts["k"][i] += full.sum(axis=other)
        post = {}
        for n in ("C", "D", "F", "G", "H"):
            post[n] = full.sum(axis=tuple(j for j, m in enumerate(names) if m != n))
        for i, s in enumerate(skills):
            post[f"K[{s}]"] = full.sum(axis=tuple(j for j, m in enumerate(names) if m != K[i]))
        posts.append(post)
    return Brute(counts, posts, float(ll))


def normalise(counts: np.ndarray, clamp: float = 1e-16) -> np.ndarray:
    """Eq. 6.5 with the thesis's clamp, for a binary child."""
    yes = np.clip(counts[..., 0] / counts.sum(axis=-1), clamp, 1 - clamp)
    return np.stack([yes, 1 - yes], axis=-1)
