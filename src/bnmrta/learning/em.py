"""Learning the task networks' tables from records by expectation maximisation (thesis Sec. 6.5).

Each record is one robot-task episode of one task network (nodes A, B, C, D, E, F, G, H and a
skill J_i with its condition K_i per required skill). F, G and the K_i are never observed, and any
recorded node may be unknown too. EM alternates:

- E-step (Eq. 6.4): for every record, the posterior of its hidden nodes given what it shows,
  under the current tables; summed over the records, the expected counts of every family
  (child and parents) of the tables that are learned.
- M-step (Eq. 6.5): each learned table row is its expected counts, normalised, and clamped to
  [1e-16, 1 - 1e-16] as the thesis does. A row whose parents no record can have keeps its value.

Records are grouped by identical pattern (the thesis's 9039 records have 2580 distinct ones) and
the E-step of each task is a handful of numpy contractions over the patterns: the sums over the
hidden nodes are taken one node at a time along the network (messages), never by enumerating
the joint.

Which tables are learned, and which tasks share one, is `Sharing`; the default is the thesis's
(F per task, G shared by the tasks with the same number of skills, H shared by all tasks; C, D and
the skill conditions fixed).

The log-likelihood is the thesis's (docs/reproducing.md §4.6): the natural log of each record's
probability under the network, omitting the constant log P(E) of an observed E and log P(D | C)
of an observed D with observed C. Root nodes A, B, E and the skills J_i have prior tables
(`Priors`, Tables 6.1, 6.2, 6.5, 6.7, 6.12, 6.15); they change the learned tables only through
records where a root is unknown.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, TypeAlias

import numpy as np
from numpy.typing import NDArray

from bnmrta.core.domain import Task
from bnmrta.core.tables import ROW_TOLERANCE, FloatArray, TableSet, battery_bin, cost_bin
from bnmrta.learning.records import Record

IntArray = NDArray[np.int64]

#: How the tasks share a table: one per task, one for all tasks (``all``, F and H), one per
#: number of skills (``k``, G), a mapping task id -> group label (tasks of a group share one;
#: unlisted tasks keep their own), or ``fixed`` (not learned).
ShareSpec: TypeAlias = Literal["task", "all", "k", "fixed"] | Mapping[str, str]
TaskSpec: TypeAlias = Sequence[Task] | Mapping[str, Sequence[str]]
Callback: TypeAlias = Callable[[int, float], None]

CLAMP = 1e-16


# =========================================================================== configuration
@dataclass(frozen=True)
class Sharing:
    """Which tables EM learns and how tasks share them (default: the thesis's, Sec. 10.2)."""

    f: ShareSpec = "task"
    g: ShareSpec = "k"
    h: ShareSpec = "all"
    c: Literal["all", "fixed"] = "fixed"
    d: Literal["all", "fixed"] = "fixed"
    k: Literal["skill", "fixed"] = "fixed"

    def __post_init__(self) -> None:
        for node, allowed in (("f", ("task", "all", "fixed")), ("g", ("task", "k", "fixed")),
                              ("h", ("task", "all", "fixed"))):
            v = getattr(self, node)
            if isinstance(v, Mapping):
                if not all(isinstance(x, str) and isinstance(y, str) for x, y in v.items()):
                    raise ValueError(f"sharing {node}: a group mapping is task id -> label")
            elif v not in allowed:
                raise ValueError(f"sharing {node}: {v!r} is not one of {', '.join(allowed)} "
                                 "or a task -> group mapping")
        if self.c not in ("all", "fixed"):
            raise ValueError(f"sharing c: {self.c!r} is not 'all' or 'fixed'")
        if self.d not in ("all", "fixed"):
            raise ValueError(f"sharing d: {self.d!r} is not 'all' or 'fixed'")
        if self.k not in ("skill", "fixed"):
            raise ValueError(f"sharing k: {self.k!r} is not 'skill' or 'fixed'")

    @classmethod
    def everything(cls) -> Sharing:
        """Learn every table: F, G and H per task, C and D shared, conditions per skill."""
        return cls(f="task", g="task", h="task", c="all", d="all", k="skill")

    def describe(self) -> dict[str, Any]:
        def one(v: ShareSpec) -> Any:
            return dict(v) if isinstance(v, Mapping) else v

        return {"F": one(self.f), "G": one(self.g), "H": one(self.h), "C": self.c, "D": self.d,
                "K": self.k}


def _thesis_skill_priors() -> dict[str, float]:
    return {"driving": 0.999, "camera": 0.5, "arm": 0.5, "sensor": 0.999}


@dataclass(frozen=True)
class Priors:
    """P(A) (Table 6.1), P(B) (6.2), P(E) (6.5; None = uniform) and P(J = has it) per skill
    (Tables 6.7, 6.12, 6.15; `skill_default` for others). They enter the log-likelihood, and the
    posteriors only of records where A, B, E or a skill is unknown."""

    a: tuple[float, float, float, float] = (0.25, 0.25, 0.25, 0.25)
    b: tuple[float, float] = (0.999, 0.001)
    e: tuple[float, ...] | None = None
    skills: Mapping[str, float] = field(default_factory=_thesis_skill_priors)
    skill_default: float = 0.5

    def __post_init__(self) -> None:
        for name, vec in (("a", self.a), ("b", self.b), ("e", self.e or (1.0,))):
            arr = np.asarray(vec, dtype=np.float64)
            if (arr < 0).any() or abs(arr.sum() - 1.0) > ROW_TOLERANCE:
                raise ValueError(f"prior {name} must be probabilities summing to 1")
        for s, p in {**self.skills, "*": self.skill_default}.items():
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"prior of skill {s!r} must be in [0, 1]")

    def skill(self, name: str) -> float:
        return self.skills.get(name, self.skill_default)

    def e_vector(self, n_bins: int) -> FloatArray:
        if self.e is None:
            return np.full(n_bins, 1.0 / n_bins)
        if len(self.e) != n_bins:
            raise ValueError(f"prior e has {len(self.e)} states, the tables have {n_bins} "
                             "battery bins")
        return np.asarray(self.e, dtype=np.float64)


def task_skills(tasks: TaskSpec) -> dict[str, tuple[str, ...]]:
    """Task id -> required skills, from `Task` objects or a mapping."""
    if isinstance(tasks, Mapping):
        out = {str(t): tuple(s) for t, s in tasks.items()}
    else:
        out = {t.id: tuple(t.skills) for t in tasks}
    for tid, skills in out.items():
        if not skills:
            raise ValueError(f"task {tid}: a task network needs at least one skill")
        if len(set(skills)) != len(skills):
            raise ValueError(f"task {tid}: skill listed twice")
    return out


# =========================================================================== encoding
@dataclass
class _TaskData:
    """One task's distinct record patterns, as evidence vectors (fixed across iterations)."""

    tid: str
    skills: tuple[str, ...]
    m: FloatArray          # (n,) how many records show the pattern
    wa: FloatArray         # (n, 4) P(A) x [A = observed]
    wb: FloatArray         # (n, 2)
    wab: FloatArray        # (n, 8) wa x wb, flattened as C's parent axes
    lc: FloatArray         # (n, 2) [C = observed]
    lh: FloatArray         # (n, 2)
    we: FloatArray         # (n, ne) [E = observed], or P(E) when unknown
    d_obs: NDArray[np.bool_]   # (n,)
    d_hot: FloatArray      # (n, nd) one-hot of the observed D bin (zeros when unknown)
    c_missing: NDArray[np.bool_]  # (n,)
    wj: FloatArray         # (n, k, 2) P(J_i) x [J_i = observed]
    inverse: IntArray      # record -> pattern, for the task's records in input order
    index: IntArray        # positions of the task's records in the input
    cache: dict[str, tuple[FloatArray, Any]] = field(default_factory=dict)

    def cached(self, name: str, table: FloatArray, compute: Callable[[], Any]) -> Any:
        """A message that depends on one table only, recomputed when that table changes (the
        tables EM does not learn keep their identity, so their messages are computed once)."""
        hit = self.cache.get(name)
        if hit is not None and hit[0] is table:
            return hit[1]
        value = compute()
        self.cache[name] = (table, value)
        return value


def _flag(v: bool | None) -> int:
    return -1 if v is None else (0 if v else 1)


def _evidence(col: IntArray, n_states: int, prior: FloatArray | None) -> FloatArray:
    """Indicator of the observed state (times its prior, when given); where unknown (-1), the
    prior, or ones."""
    n = col.shape[0]
    out = np.zeros((n, n_states))
    obs = col >= 0
    rows = np.nonzero(obs)[0]
    out[rows, col[obs]] = 1.0 if prior is None else prior[col[obs]]
    out[~obs] = 1.0 if prior is None else prior
    return out


def _observed_or_prior(col: IntArray, prior: FloatArray) -> FloatArray:
    """Indicator of the observed state (no prior: a constant the thesis's log-likelihood
    omits); the prior where unknown (-1)."""
    out = _onehot(col, prior.shape[0])
    out[col < 0] = prior
    return out


def _onehot(col: IntArray, n_states: int) -> FloatArray:
    """One-hot rows; all zeros where unknown (-1)."""
    out = np.zeros((col.shape[0], n_states))
    obs = col >= 0
    out[np.nonzero(obs)[0], col[obs]] = 1.0
    return out


def _encode(records: Sequence[Record], tasks: Mapping[str, tuple[str, ...]], tables: TableSet,
            priors: Priors, unknown_tasks: str) -> tuple[list[_TaskData], int]:
    by_task: dict[str, list[int]] = {t: [] for t in tasks}
    ignored = 0
    for i, r in enumerate(records):
        lst = by_task.get(r.task)
        if lst is None:
            if unknown_tasks == "error":
                raise ValueError(f"record {i + 1}: task {r.task!r} is not one of the tasks "
                                 f"({', '.join(tasks)})")
            ignored += 1
            continue
        lst.append(i)
    nd, ne = tables.n_cost_bins, tables.n_battery_bins
    pa = np.asarray(priors.a, dtype=np.float64)
    pb = np.asarray(priors.b, dtype=np.float64)
    pe = priors.e_vector(ne)
    out: list[_TaskData] = []
    for tid, idx in by_task.items():
        if not idx:
            continue
        skills = tasks[tid]
        rs = [records[i] for i in idx]
        dsec = np.array([np.nan if r.d is None else r.d for r in rs])
        volts = np.array([np.nan if r.e is None else r.e for r in rs])
        d_bin = np.where(np.isnan(dsec), -1,
                         cost_bin(np.nan_to_num(dsec), tables.cost_bin_width, nd))
        e_bin = np.where(np.isnan(volts), -1,
                         battery_bin(np.nan_to_num(volts, nan=3.0), tables.battery_edges))
        cols = [
            [-1 if r.a is None else min(r.a, 3) for r in rs],
            [-1 if r.b is None else (0 if r.b == "ST" else 1) for r in rs],
            [_flag(r.c) for r in rs],
            d_bin.tolist(),
            e_bin.tolist(),
            [_flag(r.h) for r in rs],
            *([_flag(r.skills.get(s)) for r in rs] for s in skills),
        ]
        mat = np.array(cols, dtype=np.int64).T
        # one mixed-radix key per record (states + 1, so -1 = unknown is 0): a 1-D unique is
        # far faster than np.unique(axis=0)
        sizes = [int(x) + 2 for x in mat.max(axis=0)]
        if math.prod(sizes) < 2**62:
            radix = np.concatenate([[1], np.cumprod(sizes[:-1])]).astype(np.int64)
            _, first, inverse, counts = np.unique((mat + 1) @ radix, return_index=True,
                                                  return_inverse=True, return_counts=True)
            pat = mat[first]
        else:  # very many skills: compare whole rows
            pat, inverse, counts = np.unique(mat, axis=0, return_inverse=True,
                                             return_counts=True)
        pj = np.array([[priors.skill(s), 1.0 - priors.skill(s)] for s in skills])
        wj = np.stack([_evidence(pat[:, 6 + i], 2, pj[i]) for i in range(len(skills))], axis=1)
        d_obs = pat[:, 3] >= 0
        wa, wb = _evidence(pat[:, 0], 4, pa), _evidence(pat[:, 1], 2, pb)
        out.append(_TaskData(
            tid=tid, skills=skills, m=counts.astype(np.float64),
            wa=wa, wb=wb, wab=(wa[:, :, None] * wb[:, None, :]).reshape(-1, 8),
            lc=_evidence(pat[:, 2], 2, None), lh=_evidence(pat[:, 5], 2, None),
            we=_observed_or_prior(pat[:, 4], pe), d_obs=d_obs,
            d_hot=_onehot(pat[:, 3], nd),
            c_missing=pat[:, 2] < 0, wj=wj,
            inverse=inverse.reshape(-1).astype(np.int64), index=np.asarray(idx, dtype=np.int64)))
    return out, ignored


# =========================================================================== E-step
@dataclass
class TaskTables:
    """The tables one task's network uses: C (4,2,2), D (2,nd), F (nd,ne,2), G (2,)*(k+2),
    H (2,2,2,2) and the conditions K (k,2,2) of its skills in order."""

    c: FloatArray
    d: FloatArray
    f: FloatArray
    g: FloatArray
    h: FloatArray
    k: FloatArray


@dataclass
class TaskCounts:
    """Expected counts of every family of one task's network, and its records' log-likelihood.

    Axes as the tables: f[d, e, f], g[c, k1..kk, g], h[c, f, g, h], c[a, b, c], d[c, d] and
    k[i, j, k] for the i-th required skill (j: has it, k: its condition)."""

    f: FloatArray
    g: FloatArray
    h: FloatArray
    c: FloatArray
    d: FloatArray
    k: FloatArray
    log_likelihood: float
    n_records: float


@functools.cache
def _states(k: int) -> IntArray:
    """The 2^k joint states of k binary skill conditions, in a G table's C order."""
    return np.array(list(itertools.product((0, 1), repeat=k)), dtype=np.int64).reshape(-1, k)


class _Messages:
    """The sums over hidden nodes of one task's patterns, shared by counts and posteriors.

    Axes: n pattern, c C, d D bin, e E bin, f F, q joint state of the skill conditions, g G.
    Every contraction is a (batched) matrix product: einsum is several times slower here.
    """

    def __init__(self, td: _TaskData, tt: TaskTables) -> None:
        k = len(td.skills)
        n = td.m.shape[0]
        nd = tt.d.shape[1]
        ne = tt.f.shape[1]
        self.k = k
        self.S = _states(k)                                            # (Q, k)
        q = self.S.shape[0]
        self.g2 = tt.g.reshape(2, q, 2)                                # (c, q, g)
        # P(D=d | C=c) enters where D is unknown, or D is known but C is not.
        self.wd = td.cached("wd", tt.d, lambda: np.where(
            td.d_obs[:, None, None],
            td.d_hot[:, None, :] * np.where(td.c_missing[:, None, None], tt.d[None], 1.0),
            tt.d[None]))                                               # (n, c, d)
        self.phi = td.cached("phi", tt.c, lambda: (td.wab @ tt.c.reshape(8, 2)) * td.lc)
        self.fe = (td.we @ tt.f.transpose(1, 0, 2).reshape(ne, nd * 2)).reshape(n, nd, 2)
        self.alpha = self.wd @ self.fe                                 # (n, c, f)
        self.psi, self.psel, self.conf = td.cached("k", tt.k, lambda: self._conditions(td, tt))
        self.gbar = (self.conf @ self.g2.transpose(1, 0, 2).reshape(q, 4)).reshape(n, 2, 2)
        self.hh = (td.lh @ tt.h.reshape(8, 2).T).reshape(n, 2, 2, 2)   # (n, c, f, g)
        self.cfg = (self.phi[:, :, None, None] * self.alpha[:, :, :, None]
                    * self.gbar[:, :, None, :])                        # (n, c, f, g) sans H
        self.z = (self.cfg * self.hh).reshape(n, 8).sum(axis=1)
        if not (self.z > 0).all():
            raise ValueError(f"task {td.tid}: a record has probability 0 under the tables; "
                             "they must not rule out what the records show")
        self.beta_f = (self.hh @ self.gbar[:, :, :, None])[..., 0]     # (n, c, f)
        self.beta_g = (self.alpha[:, :, None, :] @ self.hh)[:, :, 0, :]  # (n, c, g)
        self.beta_c = (self.alpha * self.beta_f).sum(axis=2)           # (n, c)

    def _conditions(self, td: _TaskData,
                    tt: TaskTables) -> tuple[FloatArray, FloatArray, FloatArray]:
        psi = np.matmul(td.wj.transpose(1, 0, 2), tt.k).transpose(1, 0, 2)  # (n, k, K)
        psel = psi[:, np.arange(self.k)[None, :], self.S]                   # (n, q, k)
        return psi, psel, psel.prod(axis=-1)                                # conf (n, q)

    def mu(self) -> FloatArray:
        """mu[n, i, kappa]: everything but K_i's own factor, summed with K_i = kappa."""
        n, q = self.conf.shape
        m = self.g2.transpose(0, 2, 1).reshape(4, q)                   # ((c, g), q)
        tq = (self.phi[:, :, None] * self.beta_g).reshape(n, 4) @ m     # (n, q)
        out = np.empty((n, self.k, 2))
        for i in range(self.k):
            rest = np.delete(self.psel, i, axis=2).prod(axis=2)        # (n, q)
            out[:, i, :] = (tq * rest) @ np.eye(2)[self.S[:, i]]
        return out


def _task_counts(td: _TaskData, tt: TaskTables, families: frozenset[str]) -> TaskCounts:
    ms = _Messages(td, tt)
    n = td.m.shape[0]
    nd, ne = tt.d.shape[1], tt.f.shape[1]
    r = td.m / ms.z
    ll = float(td.m @ np.log(ms.z))
    zeros = np.zeros(0)
    h = f = g = c = d = kc = zeros
    if "h" in families:
        h = tt.h * ((ms.cfg * r[:, None, None, None]).reshape(n, 8).T @ td.lh).reshape(tt.h.shape)
    if "f" in families:
        u = np.matmul(ms.wd.transpose(0, 2, 1), ms.phi[:, :, None] * ms.beta_f)  # (n, d, f)
        f = tt.f * ((td.we * r[:, None]).T @ u.reshape(n, nd * 2)).reshape(
            ne, nd, 2).transpose(1, 0, 2)
    if "g" in families:
        y = (r[:, None, None] * ms.phi[:, :, None] * ms.beta_g).reshape(n, 4)
        q = ms.conf.shape[1]
        g = (ms.g2 * (ms.conf.T @ y).reshape(q, 2, 2).transpose(1, 0, 2)).reshape(tt.g.shape)
    if "c" in families:
        c = tt.c * (td.wab.T @ (r[:, None] * td.lc * ms.beta_c)).reshape(4, 2, 2)
    if "d" in families:
        dd = ms.wd * (ms.beta_f @ ms.fe.transpose(0, 2, 1))          # (n, c, d)
        d = ((r[:, None] * ms.phi)[:, :, None] * dd).sum(axis=0)
    if "k" in families:
        mu = ms.mu()
        kc = tt.k * np.stack([(td.wj[:, i, :] * r[:, None]).T @ mu[:, i, :]
                              for i in range(ms.k)])
    return TaskCounts(f=f, g=g, h=h, c=c, d=d, k=kc, log_likelihood=ll,
                      n_records=float(td.m.sum()))


def _task_posteriors(td: _TaskData, tt: TaskTables) -> dict[str, FloatArray]:
    """Per-pattern marginal posteriors of every node of the network."""
    ms = _Messages(td, tt)
    iz = 1.0 / ms.z[:, None]
    dd = ms.wd * (ms.beta_f @ ms.fe.transpose(0, 2, 1))              # (n, c, d)
    out: dict[str, FloatArray] = {
        "C": ms.phi * ms.beta_c * iz,
        "D": (ms.phi[:, :, None] * dd).sum(axis=1) * iz,
        "F": (ms.phi[:, :, None] * ms.alpha * ms.beta_f).sum(axis=1) * iz,
        "G": (ms.phi[:, :, None] * ms.gbar * ms.beta_g).sum(axis=1) * iz,
        "H": (ms.cfg.reshape(-1, 8) @ tt.h.reshape(8, 2)) * td.lh * iz,
    }
    mu = ms.mu()
    for i, s in enumerate(td.skills):
        out[f"K[{s}]"] = ms.psi[:, i, :] * mu[:, i, :] * iz
    return out


def _tables_for(ts: TableSet, tid: str, skills: tuple[str, ...]) -> TaskTables:
    return TaskTables(c=ts.c, d=ts.d, f=ts.f_for(tid), g=ts.g_for(tid, len(skills)),
                      h=ts.h_for(tid), k=np.stack([ts.k_for(s) for s in skills]))


def expected_counts(records: Sequence[Record], tasks: TaskSpec, tables: TableSet,
                    priors: Priors | None = None) -> dict[str, TaskCounts]:
    """One E-step: the expected counts of every family, per task (tasks without records are
    left out). Records of tasks not in `tasks` are an error."""
    spec = task_skills(tasks)
    data, _ = _encode(records, spec, tables, priors or Priors(), "error")
    every = frozenset("fghcdk")
    return {td.tid: _task_counts(td, _tables_for(tables, td.tid, td.skills), every)
            for td in data}


def log_likelihood(records: Sequence[Record], tasks: TaskSpec, tables: TableSet,
                   priors: Priors | None = None) -> float:
    """The records' log-likelihood under the tables, as the thesis plots it (module doc)."""
    spec = task_skills(tasks)
    data, _ = _encode(records, spec, tables, priors or Priors(), "error")
    return float(sum(float(td.m @ np.log(_Messages(td, _tables_for(tables, td.tid,
                                                                     td.skills)).z))
                     for td in data))


def hidden_posteriors(records: Sequence[Record], tasks: TaskSpec, tables: TableSet,
                      priors: Priors | None = None) -> list[dict[str, FloatArray]]:
    """Per record, the posterior of each node given the record (Eq. 6.4): keys C, D, F, G, H
    and ``K[skill]`` for each required skill's condition; index 0 = Yes / Good / first bin."""
    spec = task_skills(tasks)
    data, _ = _encode(records, spec, tables, priors or Priors(), "error")
    out: list[dict[str, FloatArray]] = [{} for _ in records]
    for td in data:
        post = _task_posteriors(td, _tables_for(tables, td.tid, td.skills))
        for pos, pat in zip(td.index.tolist(), td.inverse.tolist(), strict=True):
            out[pos] = {key: arr[pat].copy() for key, arr in post.items()}
    return out


# =========================================================================== M-step
def _normalise(counts: FloatArray, old: FloatArray, clamp: float) -> FloatArray:
    """Eq. 6.5 row by row, clamped; rows without counts keep their (normalised) old value."""
    tot = counts.sum(axis=-1, keepdims=True)
    ok = tot > 0
    p = counts / np.where(ok, tot, 1.0)
    if p.shape[-1] == 2:
        yes = np.clip(p[..., 0], clamp, 1.0 - clamp)
        p = np.stack([yes, 1.0 - yes], axis=-1)
    elif clamp > 0:
        p = np.clip(p, clamp, 1.0 - clamp)
        p = p / p.sum(axis=-1, keepdims=True)
    old_sum = old.sum(axis=-1, keepdims=True)
    old_n = old / np.where(old_sum > 0, old_sum, 1.0)
    out: FloatArray = np.where(ok, p, old_n)
    return out


def _groups(spec: ShareSpec, node: str, tids: Sequence[str],
            k_of: Mapping[str, int]) -> dict[str, list[str]]:
    """Group label -> member tasks (of the tasks with records)."""
    out: dict[str, list[str]] = {}
    for t in tids:
        if isinstance(spec, Mapping):
            label = "group:" + spec[t] if t in spec else "task:" + t
        elif spec == "task":
            label = "task:" + t
        elif spec == "all":
            label = "*"
        elif spec == "k":
            label = f"k={k_of[t]}"
        else:
            raise AssertionError(spec)
        out.setdefault(label, []).append(t)
    if node == "g":
        for label, members in out.items():
            ks = {k_of[t] for t in members}
            if len(ks) > 1:
                raise ValueError(f"sharing g: group {label.removeprefix('group:')!r} mixes "
                                 f"tasks with {sorted(ks)} skills; G tables differ in shape")
    return out


# =========================================================================== the estimator
class EMLearner:
    """Learns a task-network table set from records by EM, in the style of scikit-learn.

    Parameters are set here and never changed by `fit`; what `fit` learns is in attributes that
    end in an underscore:

    - ``tables_``: the learned `TableSet` (fixed tables and tasks without records as in `init`);
    - ``log_likelihood_``: the log-likelihood after 0, 1, ..., n_iter_ updates;
    - ``n_iter_``: the number of M-step updates; ``stop_reason_``: "until_ll", "tol" or
      "max_iter"; ``converged_``: whether a threshold (not the iteration cap) stopped it;
    - ``n_records_``, ``n_patterns_``, ``n_ignored_``: records used, distinct patterns, records of
      other tasks skipped (`unknown_tasks="ignore"`).

    Stopping, checked after every update with the log-likelihood its E-step computed (that of
    the tables before the update): `until_ll` stops once it is >= until_ll, `tol` once its
    relative improvement over the previous one is < tol, and `max_iter` caps the updates. The
    thesis's -55860 threshold thus stops after 26 updates (the 26th E-step sees -55856.85).

    Four episodes of one task at 3-6 s and 3.3 V, one of them failed; `fit` returns the
    learner, and the learned P(F=Yes | 3-6 s, 3-4 V) moves from the expert 0.9 towards them:

    >>> sk = {"driving": True, "camera": True}
    >>> done = Record(task="T1", c=True, d=4.0, e=3.3, h=True, skills=sk)
    >>> failed = Record(task="T1", c=True, d=4.0, e=3.3, h=False, skills=sk)
    >>> em = EMLearner("expert", tol=None, max_iter=5)
    >>> em.fit([done, done, done, failed], {"T1": ("driving", "camera")}) is em
    True
    >>> em.n_iter_, em.stop_reason_, em.n_records_, em.n_patterns_
    (5, 'max_iter', 4, 2)
    >>> round(em.log_likelihood_[0], 6), round(em.log_likelihood_[-1], 6)
    (-11.410618, -11.005605)
    >>> round(float(em.tables_.f["T1"][1, 1, 0]), 6), em.tables_.name
    (0.979101, 'trained')
    """

    def __init__(self, init: TableSet | str = "expert", *, sharing: Sharing | None = None,
                 priors: Priors | None = None, until_ll: float | None = None,
                 tol: float | None = 1e-6, max_iter: int = 100, clamp: float = CLAMP,
                 unknown_tasks: Literal["error", "ignore"] = "error",
                 name: str = "trained") -> None:
        self.init = init
        self.sharing = sharing
        self.priors = priors
        self.until_ll = until_ll
        self.tol = tol
        self.max_iter = max_iter
        self.clamp = clamp
        self.unknown_tasks = unknown_tasks
        self.name = name

    _PARAMS = ("init", "sharing", "priors", "until_ll", "tol", "max_iter", "clamp",
               "unknown_tasks", "name")

    def get_params(self) -> dict[str, Any]:
        """The constructor's parameters (scikit-learn convention)."""
        return {p: getattr(self, p) for p in self._PARAMS}

    def set_params(self, **params: Any) -> EMLearner:
        """Change parameters before the next `fit`; unknown names are an error."""
        for key, value in params.items():
            if key not in self._PARAMS:
                raise ValueError(f"EMLearner has no parameter {key!r}")
            setattr(self, key, value)
        return self

    def __repr__(self) -> str:
        init = self.init.name if isinstance(self.init, TableSet) else self.init
        return (f"EMLearner(init={init!r}, until_ll={self.until_ll}, tol={self.tol}, "
                f"max_iter={self.max_iter})")

    # ----------------------------------------------------------------- helpers
    def initial_tables(self) -> TableSet:
        """The table set EM starts from (`init`, loaded when it is a name or a file)."""
        if isinstance(self.init, TableSet):
            return self.init
        from bnmrta.io.tables_file import load_tables

        return load_tables(self.init)

    def _check_params(self) -> None:
        if self.max_iter < 0:
            raise ValueError("max_iter must be >= 0")
        if self.tol is not None and not self.tol >= 0:
            raise ValueError("tol must be >= 0")
        if self.until_ll is not None and math.isnan(self.until_ll):
            raise ValueError("until_ll must be a number")
        if not 0.0 <= self.clamp < 0.5:
            raise ValueError("clamp must be in [0, 0.5)")
        if self.unknown_tasks not in ("error", "ignore"):
            raise ValueError("unknown_tasks must be 'error' or 'ignore'")

    # ----------------------------------------------------------------- fit
    def fit(self, records: Iterable[Record], tasks: TaskSpec, *,
            callback: Callback | None = None,
            on_tables: Callable[[int, TableSet], None] | None = None) -> EMLearner:
        """Run EM from `init` on `records` of `tasks`; `callback(n_updates, ll)` follows each
        update with the log-likelihood its E-step computed, `on_tables(n_updates, tables)`
        with the tables that update made (what `bnmrta.learning.holdout` scores on held-out
        missions)."""
        self._check_params()
        init = self.initial_tables()
        sharing = self.sharing or Sharing()
        priors = self.priors or Priors()
        spec = task_skills(tasks)
        recs = list(records)
        data, ignored = _encode(recs, spec, init, priors, self.unknown_tasks)
        if not data:
            raise ValueError("no records of the given tasks to learn from")
        tids = [td.tid for td in data]
        k_of = {td.tid: len(td.skills) for td in data}
        skills_of = {td.tid: td.skills for td in data}
        cur = {td.tid: _tables_for(init, td.tid, td.skills) for td in data}
        families = frozenset(n for n in "fghcdk" if getattr(sharing, n) != "fixed")
        groups = {n: _groups(getattr(sharing, n), n, tids, k_of)
                  for n in "fgh" if n in families}

        history: list[float] = []
        reason = "max_iter"
        n_iter = 0
        while n_iter < self.max_iter:
            counts = {td.tid: _task_counts(td, cur[td.tid], families) for td in data}
            ll = float(sum(c.log_likelihood for c in counts.values()))
            history.append(ll)
            cur = self._m_step(cur, counts, families, groups, skills_of)
            n_iter += 1
            if callback is not None:
                callback(n_iter, ll)
            if on_tables is not None:
                on_tables(n_iter, self._tables(init, cur, sharing, groups, skills_of,
                                               f"EM update {n_iter} from {init.name!r}", {}))
            if self.until_ll is not None and ll >= self.until_ll:
                reason = "until_ll"
                break
            if (self.tol is not None and len(history) >= 2
                    and (ll - history[-2]) / abs(history[-2]) < self.tol):
                reason = "tol"
                break
        final = sum(float(td.m @ np.log(_Messages(td, cur[td.tid]).z)) for td in data)
        history.append(float(final))

        self.log_likelihood_ = history
        self.n_iter_ = n_iter
        self.stop_reason_ = reason
        self.converged_ = reason != "max_iter"
        self.n_records_ = int(sum(td.m.sum() for td in data))
        self.n_patterns_ = int(sum(td.m.shape[0] for td in data))
        self.n_ignored_ = ignored
        self.tables_ = self._result(init, cur, sharing, groups, skills_of, priors)
        return self

    def _m_step(self, cur: dict[str, TaskTables], counts: Mapping[str, TaskCounts],
                families: frozenset[str], groups: Mapping[str, Mapping[str, list[str]]],
                skills_of: Mapping[str, tuple[str, ...]]) -> dict[str, TaskTables]:
        new = {t: TaskTables(c=tt.c, d=tt.d, f=tt.f, g=tt.g, h=tt.h, k=tt.k)
               for t, tt in cur.items()}
        clamp = self.clamp
        for node in ("f", "g", "h"):
            if node not in families:
                continue
            for members in groups[node].values():
                total = sum(getattr(counts[t], node) for t in members)
                table = _normalise(np.asarray(total), getattr(cur[members[0]], node), clamp)
                for t in members:
                    setattr(new[t], node, table)
        first = next(iter(cur.values()))
        if "c" in families:
            c = _normalise(np.asarray(sum(x.c for x in counts.values())), first.c, clamp)
            for tt in new.values():
                tt.c = c
        if "d" in families:
            d = _normalise(np.asarray(sum(x.d for x in counts.values())), first.d, clamp)
            for tt in new.values():
                tt.d = d
        if "k" in families:
            pooled: dict[str, FloatArray] = {}
            old: dict[str, FloatArray] = {}
            for t, x in counts.items():
                for i, s in enumerate(skills_of[t]):
                    pooled[s] = pooled.get(s, 0.0) + x.k[i]
                    old.setdefault(s, cur[t].k[i])
            per_skill = {s: _normalise(pooled[s], old[s], clamp) for s in pooled}
            for t, tt in new.items():
                tt.k = np.stack([per_skill[s] for s in skills_of[t]])
        return new

    def _result(self, init: TableSet, cur: Mapping[str, TaskTables], sharing: Sharing,
                groups: Mapping[str, Mapping[str, list[str]]],
                skills_of: Mapping[str, tuple[str, ...]], priors: Priors) -> TableSet:
        ll = self.log_likelihood_[-1]
        meta = {
            "trained_by": "bnmrta EM (bnmrta.learning.em.EMLearner)",
            "initial_tables": init.name,
            "records": self.n_records_,
            "patterns": self.n_patterns_,
            "iterations": self.n_iter_,
            "stop": self.stop_reason_,
            "log_likelihood": round(ll, 6),
            "sharing": sharing.describe(),
            "clamp": self.clamp,
        }
        desc = (f"Learned by EM from {init.name!r} on {self.n_records_} records of "
                f"{len(cur)} tasks: {self.n_iter_} iterations, log-likelihood {ll:.2f}.")
        return self._tables(init, cur, sharing, groups, skills_of, desc, meta)

    def _tables(self, init: TableSet, cur: Mapping[str, TaskTables], sharing: Sharing,
                groups: Mapping[str, Mapping[str, list[str]]],
                skills_of: Mapping[str, tuple[str, ...]], description: str,
                meta: dict[str, Any]) -> TableSet:
        """The table set of the tasks' current tables (shared ones under their group's key)."""
        f, g, h, k = dict(init.f), dict(init.g), dict(init.h), dict(init.k)
        for node, scoped in (("f", f), ("g", g), ("h", h)):
            if node not in groups:
                continue
            for label, members in groups[node].items():
                table = getattr(cur[members[0]], node)
                if label == "*" or label.startswith("k="):
                    scoped[label] = table
                    for t in members:
                        scoped.pop(t, None)
                else:
                    for t in members:
                        scoped[t] = table
        if sharing.k == "skill":
            for t, tt in cur.items():
                for i, s in enumerate(skills_of[t]):
                    k[s] = tt.k[i]
        first = next(iter(cur.values()))
        c = first.c if sharing.c == "all" else init.c
        d = first.d if sharing.d == "all" else init.d
        normalised = all(abs(arr.sum(axis=-1) - 1.0).max() <= ROW_TOLERANCE
                         for arr in h.values())
        return init.with_tables(name=self.name, description=description, f=f, g=g, h=h, k=k,
                                c=c, d=d, normalised=normalised or init.normalised, meta=meta)

    # ----------------------------------------------------------------- after fit
    def score(self, records: Iterable[Record], tasks: TaskSpec) -> float:
        """The log-likelihood of `records` under the learned tables."""
        return log_likelihood(list(records), tasks, self.tables_, self.priors)
