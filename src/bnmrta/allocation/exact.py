"""The exact Selection Stage: the proven best allocation under Rules I-VI and Eq. 6.8.

Order (docs/reproducing.md §3.2, docs/allocation.md): Rule VI (allocated tasks per priority,
highest first), Rule IV (allocated tasks), Rule V (assigned robots), Eq. 6.8, then the robot-order
tie-break of `result.tie_vector`. Everything is compared in integers: Eq. 6.8 is

    V = sum over allocated t of (1 / k_t) sum_{r in team t} q[r, t]

and `lcm * V` is an integer (`problem.weight`; q are the rates on the problem's decimal grid), so
ties are exact and HiGHS never has to tell apart two numbers closer than one unit. What we prove
ourselves is checked in integers (feasibility, every count, V, the team certificates); what a
MILP answers ("optimal", "infeasible") is HiGHS's branch-and-bound on integer data with a zero
gap, trusted as in any MILP work.

How the order is solved, and why each step is exact:

1. Task choice (Rules VI, IV, V) is a MILP over y_t = "task t is allocated" with the robots'
   assignment x relaxed to [0, 1]. For a fixed 0/1 y, the x constraints (each robot at most one
   task, each allocated count task exactly k_t robots, an `all:` task its whole team) form a
   bipartite incidence matrix, totally unimodular with an integral right-hand side: the
   relaxation has the same optimum as the integer problem for every y, so only y needs branching.
   Rule IV needs no stage of its own: it is the sum of Rule VI's counts, fixed once they are.
   The counts are maximised in one solve with integer weights when that is provably exact
   (`_count_weights`), otherwise one solve per level.
2. Eq. 6.8 is maximised over the same model with the counts pinned by `>=` rows (the counts are
   lexicographic maxima, so `>=` on every count forces equality). First, though, one LP with
   the objective F + V / M (F the weighted counts, V / M < 1/2) is tried: when its y is
   integral it settles the counts exactly and gives a y that step 4 only has to prove
   (`_counts_with_value`); this is the common case and saves two MILPs.
3. The teams for the chosen y are recomputed by `linear_sum_assignment` on integer costs (each
   MR task expanded into k_t slots): an exact assignment optimum, floats holding integers < 2**53.
   Exact robot potentials from Bellman-Ford on the exchange graph are then checked in integers:
   a dual certificate that the teams are optimal for this task set, and their tight graph tells
   whether another optimal set of teams exists (an alternating cycle or path).
4. A second MILP asks whether another task set reaches the same counts and at least the same V;
   if none does, the task set is the unique optimum. (Skipped when every staffable task is
   allocated: any other task set would drop one and lose a Rule VI count.)
5. Ties. If only the teams tie (step 3), `_tie_break_teams` works on the certificate's tight
   graph, where every b-matching that fills the tasks and employs the positive-potential robots
   is optimal: it fixes the assignment vector position by position in task-major, robot-minor
   order with LP queries (still totally unimodular). If task sets tie (step 4), `_tie_break`
   does the same on the whole model with binary x and the counts and V pinned. Every allocation
   a query returns is re-checked in integers.

Small problems (`allocation.small`: at most `MAX_LEAVES` allocations to try, as in a
mission's auctions) skip steps 1-5: a depth-first enumeration in the tie-break's order returns
the same optimum, tie-break included (tests/allocation/test_small.py checks it against HiGHS).

Fast path: when every staffable task can be allocated at once (so for a pure SR instance whose
tasks can all be matched), steps 1, 2 and 4 are unnecessary: every count is at its maximum and
step 3 is the proof. This is the assignment problem that scales to 1000 x 1000.

A time limit that bites returns the best allocation known (never worse than `greedy` or
`auction`) with `optimal=False`, the cut stage in `status`, and the Eq. 6.8 gap when the counts
were proven.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint, linear_sum_assignment, milp
from scipy.sparse.csgraph import (
    NegativeCycleError,
    bellman_ford,
    breadth_first_order,
    connected_components,
)

from bnmrta.allocation.auction import solve as auction_solve
from bnmrta.allocation.greedy import solve as greedy_solve
from bnmrta.allocation.problem import AllocationProblem
from bnmrta.allocation.result import Allocation, exact_value, make_allocation, rank_key
from bnmrta.allocation.small import best_teams, leaf_bound

Teams = dict[int, tuple[int, ...]]

#: The largest integer objective we let HiGHS optimise in one weighted solve; beyond it the
#: counting stages are solved one level at a time. Far below 2**53, and small enough that HiGHS's
#: 1e-6 feasibility and gap tolerances are orders of magnitude below one unit.
MAX_WEIGHTED_OBJECTIVE = 2**31
#: Largest Eq. 6.8 value in integer units handed to HiGHS as a constraint row.
MAX_VALUE_UNITS = 2**50
#: Certification rounds before giving up (each either proves or strictly improves).
MAX_ROUNDS = 50
#: Candidates per task in the first, sparse exchange graph of `certify_teams`.
SPARSE_CANDIDATES = 16
#: Small problems, with at most this many leaves (`small.leaf_bound`), are enumerated
#: (`small.best_teams`) rather than solved with HiGHS (measured on random 6-robot auctions: at
#: most 4.4 ms, median 1.3 ms near the bound, where the MILP stages take 8.5 ms median).
MAX_LEAVES = 100_000


class _Deadline:
    def __init__(self, limit: float | None) -> None:
        self.start = time.perf_counter()
        self.limit = limit

    def remaining(self) -> float | None:
        if self.limit is None:
            return None
        return max(self.limit - (time.perf_counter() - self.start), 1e-3)

    def elapsed(self) -> float:
        return time.perf_counter() - self.start


class _TimeUp(Exception):
    """A stage hit the time limit: the best allocation known and what is proven about it.

    `bound` is an upper bound on Eq. 6.8 (integer units) valid among allocations with the rule
    counts `counts` (Rule VI, IV, V as in `rank_key`), when those are proven maxima.
    """

    def __init__(self, teams: Teams, status: str, bound: float | None = None,
                 counts: tuple[tuple[int, ...], int, int] | None = None) -> None:
        super().__init__(status)
        self.teams = teams
        self.status = status
        self.bound = bound
        self.counts = counts


# --------------------------------------------------------------------------- exact teams


def assign_teams(problem: AllocationProblem, tasks_on: Sequence[int]) -> Teams | None:
    """The best teams (exact, Eq. 6.8) for exactly the tasks `tasks_on`, or None if impossible."""
    teams: Teams = {}
    taken: set[int] = set()
    count_tasks: list[int] = []
    for t in sorted(tasks_on):
        if not problem.staffable[t]:
            return None
        fixed = problem.fixed_team[t]
        if fixed is None:
            count_tasks.append(t)
            continue
        if not taken.isdisjoint(fixed):
            return None
        taken.update(fixed)
        teams[t] = fixed
    if not count_tasks:
        return teams
    pool = np.array([r for r in range(problem.n_robots) if r not in taken], dtype=np.int64)
    slots = np.repeat(np.array(count_tasks, dtype=np.int64),
                      [problem.team_size[t] for t in count_tasks])
    if len(slots) > len(pool):
        return None
    ok = problem.eligible[np.ix_(pool, slots)]
    per = np.array([problem.lcm // problem.team_size[t] for t in slots], dtype=np.int64)
    w = problem.q[np.ix_(pool, slots)] * per[None, :]
    cost = np.where(ok, -w.astype(np.float64), np.inf)
    try:
        rows, cols = linear_sum_assignment(cost)
    except ValueError:  # no assignment avoids the forbidden pairs
        return None
    if len(cols) < len(slots) or not np.isfinite(cost[rows, cols]).all():
        return None
    members: dict[int, list[int]] = {t: [] for t in count_tasks}
    for i, j in zip(rows, cols, strict=True):
        members[int(slots[j])].append(int(pool[i]))
    for t, rs in members.items():
        teams[t] = tuple(sorted(rs))
    return teams


@dataclass
class TeamCertificate:
    """Exact robot potentials proving `teams` optimal for their task set, and uniqueness."""

    potentials: dict[int, int] = field(default_factory=dict)
    task_potentials: dict[int, int] = field(default_factory=dict)
    unique: bool = True


@dataclass(frozen=True)
class _Exchanges:
    """The robots that may trade places in the count tasks of `teams`, and what each trade is
    worth: the data of the exchange graph that `certify_teams` searches.

    `pool` are the robots outside every fixed (`all:`) team, `node[r]` is robot r's index in
    `pool` (-1 outside it; node `len(pool)` is the source), `holds[r]` whether r is in a team,
    and `cands[t]`, `wts[t]` the pool robots eligible for task t with their Eq. 6.8 weights.
    """

    count_tasks: list[int]
    pool: NDArray[np.int64]
    node: NDArray[np.int64]
    holds: NDArray[np.bool_]
    cands: dict[int, NDArray[np.int64]]
    wts: dict[int, NDArray[np.int64]]

    @property
    def n(self) -> int:
        return len(self.pool)


def _exchanges(problem: AllocationProblem, teams: Teams, count_tasks: list[int]) -> _Exchanges:
    """Collect the candidates and integer weights of every count task of `teams`."""
    n_r = problem.n_robots
    in_pool = np.ones(n_r, dtype=np.bool_)
    for t, team in teams.items():
        if problem.fixed_team[t] is not None:
            in_pool[list(team)] = False
    pool = np.flatnonzero(in_pool)
    node = np.full(n_r, -1, dtype=np.int64)
    node[pool] = np.arange(len(pool))
    holds = np.zeros(n_r, dtype=np.bool_)
    cands: dict[int, NDArray[np.int64]] = {}
    wts: dict[int, NDArray[np.int64]] = {}
    for t in count_tasks:
        cand = pool[problem.eligible[pool, t]]
        cands[t] = cand
        wts[t] = problem.q[cand, t].astype(np.int64) * (problem.lcm // problem.team_size[t])
        holds[list(teams[t])] = True
    return _Exchanges(count_tasks, pool, node, holds, cands, wts)


def _potentials(problem: AllocationProblem, teams: Teams, ex: _Exchanges,
                keep: dict[int, NDArray[np.bool_]]) -> NDArray[np.int64]:
    """u = minus the shortest distances from a source joined to every robot by length 0."""
    n = ex.n
    src: list[NDArray[np.int64]] = []
    dst: list[NDArray[np.int64]] = []
    lens: list[NDArray[np.int64]] = []
    for t in ex.count_tasks:
        cand, w_c = ex.cands[t][keep[t]], ex.wts[t][keep[t]]
        for a in teams[t]:
            other = cand != a
            src.append(np.full(int(other.sum()), ex.node[a], dtype=np.int64))
            dst.append(ex.node[cand[other]])
            lens.append(problem.weight(a, t) - w_c[other])
    s = np.concatenate([*src, np.full(n, n, dtype=np.int64)])
    d = np.concatenate([*dst, np.arange(n, dtype=np.int64)])
    ln = np.concatenate([*lens, np.zeros(n, dtype=np.int64)])
    order = np.lexsort((d, s))
    s, d, ln = s[order], d[order], ln[order]
    indptr = np.searchsorted(s, np.arange(n + 2)).astype(np.int64)
    graph = sparse.csr_matrix((ln.astype(np.float64), d, indptr), shape=(n + 1, n + 1))
    try:
        dist = bellman_ford(graph, directed=True, indices=n)
    except NegativeCycleError:
        raise RuntimeError("internal error: teams are not optimal for their task set") from None
    u = np.zeros(problem.n_robots, dtype=np.int64)
    u[ex.pool] = np.rint(-dist[:n]).astype(np.int64)
    return u


def certify_teams(problem: AllocationProblem, teams: Teams) -> TeamCertificate:
    """Prove in integers that no other teams for the same tasks have a larger Eq. 6.8.

    LP duality for the b-matching: potentials u_r >= 0 (0 for idle robots) and v_t with
    u_r + v_t >= w[r, t] for every eligible pair and equality on the chosen pairs. They are the
    shortest distances from a source in the exchange graph (edge a -> b of length
    w[a, t] - w[b, t] when a holds t and b could take a's place), which has no negative cycle
    exactly when the teams are optimal. The chosen teams are the only optimal ones iff the graph
    of tight exchanges has no cycle and no path from a zero-potential robot in a team to an idle
    robot (every other optimum differs by such alternating cycles and paths).
    """
    count_tasks = [t for t in sorted(teams) if problem.fixed_team[t] is None]
    if not count_tasks:
        return TeamCertificate()
    ex = _exchanges(problem, teams, count_tasks)
    u, v = _dual_certificate(problem, teams, ex)
    pots = {int(r): int(u[r]) for r in ex.pool}
    return TeamCertificate(potentials=pots, task_potentials=v,
                           unique=_no_other_optimum(teams, ex, u, v))


def _dual_certificate(problem: AllocationProblem, teams: Teams,
                      ex: _Exchanges) -> tuple[NDArray[np.int64], dict[int, int]]:
    """Robot and task potentials that satisfy every dual constraint, checked in integers.

    Shortest paths on a sparse exchange graph first (each task's best few candidates), then
    the exact check on every pair; violated pairs join the graph and the paths are redone.
    Any potentials that pass the check are a certificate, however they were found.
    """
    keep = _sparse_candidates(teams, ex)
    for _ in range(MAX_ROUNDS):
        u = _potentials(problem, teams, ex, keep)
        if (u[ex.pool] < 0).any() or (u[ex.pool[~ex.holds[ex.pool]]] != 0).any():
            raise RuntimeError("internal error: team certificate failed (robot potentials)")
        v: dict[int, int] = {}
        violated = False
        for t in ex.count_tasks:
            v[t] = _task_potential(problem, t, teams[t], u)
            violated |= _admit_violations(ex, keep, t, u, v[t])
        if not violated:
            return u, v
    raise RuntimeError("internal error: team certificate did not converge")


def _sparse_candidates(teams: Teams, ex: _Exchanges) -> dict[int, NDArray[np.bool_]]:
    """Per task, the candidates of the first graph: the best few and the current holders."""
    keep: dict[int, NDArray[np.bool_]] = {}
    for t in ex.count_tasks:
        k = keep[t] = np.zeros(len(ex.cands[t]), dtype=np.bool_)
        if len(k) > SPARSE_CANDIDATES:
            k[np.argpartition(-ex.wts[t], SPARSE_CANDIDATES)[:SPARSE_CANDIDATES]] = True
        else:
            k[:] = True
        k |= np.isin(ex.cands[t], teams[t])  # co-holders' 2-cycles make v_t consistent
    return keep


def _task_potential(problem: AllocationProblem, t: int, team: tuple[int, ...],
                    u: NDArray[np.int64]) -> int:
    """v_t: the one value w[a, t] - u_a shared by every holder a of t (tight on chosen pairs)."""
    vals = {problem.weight(a, t) - int(u[a]) for a in team}
    if len(vals) != 1:
        raise RuntimeError("internal error: team certificate failed (task potential)")
    return vals.pop()


def _admit_violations(ex: _Exchanges, keep: dict[int, NDArray[np.bool_]], t: int,
                      u: NDArray[np.int64], v_t: int) -> bool:
    """Add task t's pairs that break u_r + v_t >= w[r, t] to the graph; True if there were any."""
    bad = u[ex.cands[t]] + v_t - ex.wts[t] < 0
    if not bad.any():
        return False
    if keep[t][bad].all():
        raise RuntimeError("internal error: team certificate failed (duals)")
    keep[t] |= bad
    return True


def _tight_exchanges(teams: Teams, ex: _Exchanges, u: NDArray[np.int64],
                     v: dict[int, int]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Edges holder -> outsider of zero slack: the trades that keep Eq. 6.8 unchanged."""
    ts: list[NDArray[np.int64]] = []
    td: list[NDArray[np.int64]] = []
    for t in ex.count_tasks:
        slack = u[ex.cands[t]] + v[t] - ex.wts[t]
        tight = ex.cands[t][(slack == 0) & ~np.isin(ex.cands[t], teams[t])]
        for a in teams[t]:
            ts.append(np.full(len(tight), ex.node[a], dtype=np.int64))
            td.append(ex.node[tight])
    e_s = np.concatenate(ts) if ts else np.zeros(0, dtype=np.int64)
    e_d = np.concatenate(td) if td else np.zeros(0, dtype=np.int64)
    return e_s, e_d


def _no_other_optimum(teams: Teams, ex: _Exchanges, u: NDArray[np.int64],
                      v: dict[int, int]) -> bool:
    """True iff the tight graph has no cycle and no path from a zero-potential holder to an
    idle robot: then no other teams reach the same Eq. 6.8."""
    e_s, e_d = _tight_exchanges(teams, ex, u, v)
    if len(e_s) == 0:
        return True
    n, pool, node, holds = ex.n, ex.pool, ex.node, ex.holds
    tight_graph = sparse.csr_matrix((np.ones(len(e_s)), (e_s, e_d)), shape=(n + 1, n + 1))
    n_comp, _ = connected_components(tight_graph, directed=True, connection="strong")
    if n_comp != n + 1:
        return False
    starts = node[pool[holds[pool] & (u[pool] == 0)]]
    if not len(starts):
        return True
    links = sparse.csr_matrix(
        (np.ones(len(e_s) + len(starts)),
         (np.concatenate([e_s, np.full(len(starts), n)]),
          np.concatenate([e_d, starts]))), shape=(n + 1, n + 1))
    reach = breadth_first_order(links, n, directed=True, return_predecessors=False)
    idle = np.zeros(n + 1, dtype=np.bool_)
    idle[node[pool[~holds[pool]]]] = True
    return not idle[reach].any()


# --------------------------------------------------------------------------- the MILP model


class _Model:
    """Variables: x[r, t] for each eligible pair of a staffable count task, then y[t]."""

    def __init__(self, problem: AllocationProblem) -> None:
        self.p = problem
        n_t, n_r = problem.n_tasks, problem.n_robots
        count_task = np.array([f is None and ok for f, ok in
                               zip(problem.fixed_team, problem.staffable, strict=True)],
                              dtype=np.bool_)
        xt, xr = np.nonzero((problem.eligible & count_task[None, :]).T)  # task-major order
        self.xr = xr.astype(np.int64)
        self.xt = xt.astype(np.int64)
        self.nx = len(self.xr)
        self.n = self.nx + n_t
        fixed = [(r, t) for t in range(n_t) if problem.fixed_team[t] is not None
                 and problem.staffable[t] for r in problem.fixed_team[t] or ()]
        counts_t = np.flatnonzero(np.array([f is None for f in problem.fixed_team], dtype=bool))
        k = np.array(problem.team_size, dtype=np.float64)
        jx = np.arange(self.nx)
        # robot rows: each robot takes at most one task (Rule I); task rows: a count task takes
        # exactly k_t robots or none (Rule II); an `all:` task's y uses each of its robots.
        rows = np.concatenate([self.xr, [r for r, _ in fixed], n_r + self.xt, n_r + counts_t])
        cols = np.concatenate([jx, [self.nx + t for _, t in fixed], jx, self.nx + counts_t])
        vals = np.concatenate([np.ones(self.nx), np.ones(len(fixed)), np.ones(self.nx),
                               -k[counts_t]])
        a = sparse.csr_matrix((vals, (rows.astype(np.int64), cols.astype(np.int64))),
                              shape=(n_r + n_t, self.n))
        lo = np.concatenate([np.full(n_r, -np.inf), np.zeros(n_t)])
        hi = np.concatenate([np.ones(n_r), np.zeros(n_t)])
        self.base = LinearConstraint(a, lo, hi)
        self.ub = np.ones(self.n)
        self.ub[self.nx:][~np.array(problem.staffable, dtype=bool)] = 0.0
        per = np.array([problem.lcm // kk if kk else 0 for kk in problem.team_size],
                       dtype=np.int64)
        self.value = np.zeros(self.n)  # Eq. 6.8 in integer units
        self.value[: self.nx] = problem.q[self.xr, self.xt] * per[self.xt]
        for t in range(n_t):
            team = problem.fixed_team[t]
            if team is not None and problem.staffable[t]:
                self.value[self.nx + t] = sum(problem.weight(r, t) for r in team)
        self.robots_row = np.zeros(self.n)
        self.robots_row[self.nx:] = problem.team_size
        self.level_rows = []
        prio = np.array(problem.priority, dtype=np.int64)
        for p in problem.levels:
            row = np.zeros(self.n)
            row[self.nx:][prio == p] = 1.0
            self.level_rows.append(row)

    @property
    def pairs(self) -> list[tuple[int, int]]:
        return list(zip(self.xr.tolist(), self.xt.tolist(), strict=True))

    def count_rows(self, counts: Sequence[int], robots: int) -> list[LinearConstraint]:
        """Pin the Rule VI counts and Rule V's robots at their lexicographic maxima."""
        out = [LinearConstraint(row.reshape(1, -1), c - 0.5, np.inf)
               for row, c in zip(self.level_rows, counts, strict=True)]
        out.append(LinearConstraint(self.robots_row.reshape(1, -1), robots - 0.5, np.inf))
        return out

    def solve(self, objective: NDArray[np.float64], extra: Sequence[LinearConstraint],
              deadline: _Deadline, *, binary_x: bool = False, relax: bool = False,
              lb: NDArray[np.float64] | None = None,
              ub: NDArray[np.float64] | None = None) -> _Solved:
        """Maximise `objective`; HiGHS with a zero relative gap (`relax`: the LP only)."""
        integrality = np.ones(self.n)
        if not binary_x:
            integrality[: self.nx] = 0
        if relax:
            integrality[:] = 0
        # HiGHS's presolve costs more than it saves on these assignment-shaped models (measured:
        # 2-10x slower infeasibility proofs at 100 x 100).
        options: dict[str, object] = {"mip_rel_gap": 0.0, "presolve": False}
        rem = deadline.remaining()
        if rem is not None:
            options["time_limit"] = rem
        res = milp(-objective, constraints=[self.base, *extra], integrality=integrality,
                   bounds=Bounds(np.zeros(self.n) if lb is None else lb,
                                 self.ub if ub is None else ub), options=options)
        y = None
        if res.x is not None and relax:
            ys = res.x[self.nx:]
            if np.all(np.minimum(ys, 1.0 - ys) < 1e-9):
                y = [t for t in range(self.p.n_tasks) if ys[t] > 0.5]
        elif res.x is not None:
            y = [t for t in range(self.p.n_tasks) if res.x[self.nx + t] > 0.5]
        bound = getattr(res, "mip_dual_bound", None)
        return _Solved(status=int(res.status), tasks_on=y, x=res.x,
                       bound=None if bound is None else -float(bound),
                       value=None if res.fun is None else -float(res.fun))

    def teams_from_x(self, x: NDArray[np.float64]) -> Teams:
        teams: dict[int, list[int]] = {}
        for j in np.flatnonzero(x[: self.nx] > 0.5):
            teams.setdefault(int(self.xt[j]), []).append(int(self.xr[j]))
        for t in range(self.p.n_tasks):
            team = self.p.fixed_team[t]
            if team is not None and x[self.nx + t] > 0.5:
                teams[t] = list(team)
        return {t: tuple(sorted(rs)) for t, rs in teams.items()}


@dataclass
class _Solved:
    status: int
    tasks_on: list[int] | None
    x: NDArray[np.float64] | None
    bound: float | None
    value: float | None

    @property
    def optimal(self) -> bool:
        return self.status == 0 and self.x is not None

    @property
    def infeasible(self) -> bool:
        return self.status == 2


# --------------------------------------------------------------------------- stages


def _count_weights(problem: AllocationProblem) -> list[int] | None:
    """Integer weights W_j with: sum_j W_j c_j + n_robots ranks allocations exactly like the
    lexicographic (c_0, c_1, ..., n_robots), or None when they would be too large.

    Proof: let n_j be the number of tasks at level j and N an upper bound on assigned robots.
    Set W_last = N + 1 and W_{j-1} = W_j (n_j + 1). By induction the tail
    sum_{i >= j} W_i c_i + n_robots <= sum_{i >= j} W_i n_i + N < W_{j-1}, so the first level
    where two allocations differ decides the weighted sum, and n_robots decides only when all
    counts agree.
    """
    n_robot_max = min(problem.n_robots, sum(problem.team_size))
    sizes = [sum(1 for t in range(problem.n_tasks) if problem.priority[t] == p)
             for p in problem.levels]
    weights = [0] * len(sizes)
    w = n_robot_max + 1
    for j in range(len(sizes) - 1, -1, -1):
        weights[j] = w
        w *= sizes[j] + 1
    if w > MAX_WEIGHTED_OBJECTIVE:
        return None
    return weights


def _counts_with_value(model: _Model,
                       deadline: _Deadline) -> tuple[list[int], int, list[int]] | None:
    """Stages 1 and 2 in one LP when it can: maximise F + V / M over the relaxation.

    F is the weighted count objective of `_count_weights` (integral), V the Eq. 6.8 units and
    M = 2 (1 + the sum of all V coefficients) > 2 V, so 0 <= V / M < 1/2. The LP value bounds
    F* + V / M >= F* from above; if its y is integral, that y is attained (the x part is then
    integral, see the module docstring) and F(y) > LP - 1/2 >= F* - 1/2 proves F(y) = F*.
    V(y) is the relaxation's best among those counts only up to HiGHS's tolerances, so the
    certification stage proves or improves it. None (fractional y, or weights too large) means
    "use the separate stages".
    """
    p = model.p
    weights = _count_weights(p)
    if weights is None:
        return None
    f = sum((w * row for w, row in zip(weights, model.level_rows, strict=True)),
            start=np.zeros(model.n)) + model.robots_row
    objective = f + model.value / (2.0 * (float(model.value.sum()) + 1.0))
    lp = model.solve(objective, [], deadline, relax=True)
    if lp.optimal and lp.tasks_on is not None and lp.value is not None:
        teams = assign_teams(p, lp.tasks_on)
        if teams is not None:
            counts, robots = _counts_of(p, teams)
            if sum(w * c for w, c in zip(weights, counts, strict=True)) + robots \
                    > lp.value - 0.5 + 1e-6:
                return counts, robots, sorted(teams)
    # A fractional relaxation: the MILP on this perturbed objective measured 10-40x slower
    # than the separate count and Eq. 6.8 stages, so the caller falls back to those.
    return None


def _best_counts(model: _Model, deadline: _Deadline) -> tuple[list[int], int, _Solved]:
    """Stage 1: the lexicographic maximum of (Rule VI counts, Rule V robots)."""
    p = model.p
    weights = _count_weights(p)
    if weights is not None:
        obj = sum((w * row for w, row in zip(weights, model.level_rows, strict=True)),
                  start=np.zeros(model.n)) + model.robots_row
        res = _maximise_counts(model, obj, [], deadline, "Rule VI/V counts")
        assert res.x is not None
        best = [round(float(row @ res.x)) for row in model.level_rows]
        return best, round(float(model.robots_row @ res.x)), res
    counts: list[int] = []
    extra: list[LinearConstraint] = []
    for j, row in enumerate(model.level_rows):
        res = _maximise_counts(model, row, extra, deadline, f"Rule VI level {p.levels[j]}")
        assert res.x is not None
        counts.append(round(float(row @ res.x)))
        extra.append(LinearConstraint(row.reshape(1, -1), counts[-1] - 0.5, np.inf))
    res = _maximise_counts(model, model.robots_row, extra, deadline, "Rule V robots")
    assert res.x is not None
    return counts, round(float(model.robots_row @ res.x)), res


def _maximise_counts(model: _Model, objective: NDArray[np.float64],
                     extra: Sequence[LinearConstraint], deadline: _Deadline,
                     stage: str) -> _Solved:
    """Maximise a count objective over y: the LP relaxation first, the MILP if needed.

    The relaxation bounds the objective from above; when its y is integral the bound is attained
    (for a 0/1 y the x part is integral, see the module docstring), so it is the optimum. The
    returned x is then replaced by 0/1 values for y, which is all the callers read.
    """
    lp = model.solve(objective, extra, deadline, relax=True)
    if lp.optimal and lp.tasks_on is not None and lp.value is not None and lp.x is not None:
        teams = assign_teams(model.p, lp.tasks_on)
        if teams is not None:
            x = lp.x.copy()
            x[model.nx:] = 0.0
            x[[model.nx + t for t in lp.tasks_on]] = 1.0
            if float(objective[model.nx:] @ x[model.nx:]) >= lp.value - 0.5 and \
                    all(float(np.ravel(c.A @ x)[0]) >= float(np.ravel(c.lb)[0]) for c in extra):
                lp.x = x
                return lp
    res = model.solve(objective, extra, deadline)
    _require(res, stage, model.p)
    return res


def _require(res: _Solved, stage: str, problem: AllocationProblem | None = None) -> None:
    if res.optimal:
        return
    if res.status == 1:
        teams: Teams = {}
        if problem is not None and res.tasks_on is not None:
            teams = assign_teams(problem, res.tasks_on) or {}
        raise _TimeUp(teams, f"time limit in the {stage} stage; not proven optimal")
    raise RuntimeError(f"HiGHS failed in the {stage} stage (status {res.status})")


def _counts_of(problem: AllocationProblem, teams: Teams) -> tuple[list[int], int]:
    key = rank_key(problem, teams)
    return list(key[0]), key[2]


def _units_to_rate(problem: AllocationProblem, units: float) -> float:
    return units / (problem.scale * problem.lcm)


@dataclass
class _TieSearch:
    """The state of a robot-order tie-break: the current witness and the fixed positions."""

    witness: Teams
    lb: NDArray[np.float64]
    ub: NDArray[np.float64]
    col: dict[tuple[int, int], int]
    used: set[int] = field(default_factory=set)


TieQuery = Callable[[NDArray[np.float64], NDArray[np.float64]], Teams | None]


def _fix_team(problem: AllocationProblem, t: int, s: _TieSearch, query: TieQuery) -> None:
    """Fix task t's team robot by robot, lowest first: for each seat, ask whether an optimal
    allocation seats a lower free robot there (`query(row, objective)` returns one, or None),
    then fix the seat and exclude every robot not in the final team."""
    col, lb, ub = s.col, s.lb, s.ub
    n = len(lb)
    prev = -1
    for _ in range(problem.team_size[t]):
        while True:
            m = min(r for r in s.witness[t] if r > prev)
            cand = [r for r in range(prev + 1, m)
                    if r not in s.used and (r, t) in col and ub[col[(r, t)]] > 0.5]
            if not cand:
                break
            row = np.zeros(n)
            obj = np.zeros(n)
            for r in cand:
                row[col[(r, t)]] = 1.0
                obj[col[(r, t)]] = float(m - r)
            found = query(row, obj)
            if found is None:
                for r in cand:
                    ub[col[(r, t)]] = 0.0
                break
            s.witness = found
        lb[col[(m, t)]] = ub[col[(m, t)]] = 1.0
        prev = m
    s.used.update(s.witness[t])
    for r in range(problem.n_robots):
        if (r, t) in col and r not in s.witness[t]:
            ub[col[(r, t)]] = 0.0


def _tie_break_teams(problem: AllocationProblem, teams: Teams, cert: TeamCertificate,
                     deadline: _Deadline) -> Teams:
    """The tie-break among optimal teams for a fixed task set, on the certificate's tight graph.

    By complementary slackness with the certified potentials, the optimal teams for this task
    set are exactly the b-matchings that use only tight pairs, fill every task and assign every
    robot of positive potential; all of them have the same Eq. 6.8. So no value row is needed,
    and with the position fixings and "a lower robot" rows (laminar on each side of the bipartite
    graph) the constraint matrix stays totally unimodular: each query is an LP whose basic
    optimum is integral. Fractional answers (never expected) fall back to a MILP.
    """
    count_tasks = [t for t in sorted(teams) if problem.fixed_team[t] is None]
    u, v = cert.potentials, cert.task_potentials
    pairs = [(r, t) for t in count_tasks for r in range(problem.n_robots)
             if r in u and problem.eligible[r, t] and u[r] + v[t] == problem.weight(r, t)]
    col = {pair: j for j, pair in enumerate(pairs)}
    n = len(pairs)
    robots = sorted(u)
    row_of = {r: i for i, r in enumerate(robots)}
    rows, cols = [], []
    for j, (r, t) in enumerate(pairs):
        rows += [row_of[r], len(robots) + count_tasks.index(t)]
        cols += [j, j]
    a = sparse.csr_matrix((np.ones(len(rows)), (rows, cols)),
                          shape=(len(robots) + len(count_tasks), n))
    lo = np.array([1.0 if u[r] > 0 else 0.0 for r in robots]
                  + [float(problem.team_size[t]) for t in count_tasks])
    hi = np.array([1.0] * len(robots) + [float(problem.team_size[t]) for t in count_tasks])
    base = LinearConstraint(a, lo, hi)
    lb, ub = np.zeros(n), np.ones(n)
    target = exact_value(problem, teams)
    state = _TieSearch(dict(teams), lb, ub, col)

    def query(row: NDArray[np.float64], objective: NDArray[np.float64]) -> Teams | None:
        extra = [base, LinearConstraint(row.reshape(1, -1), 1.0, np.inf)]
        for integral in (False, True):
            options: dict[str, object] = {"presolve": False, "mip_rel_gap": 0.0}
            rem = deadline.remaining()
            if rem is not None:
                options["time_limit"] = rem
            res = milp(-objective, constraints=extra, integrality=np.full(n, float(integral)),
                       bounds=Bounds(lb, ub), options=options)
            if res.status == 1:
                raise _TimeUp(state.witness, "time limit while breaking ties; the allocation "
                              "is optimal under Eq. 6.8 but the robot-order tie-break is "
                              "unproven", target, rank_key(problem, state.witness)[:3])
            if res.status == 2 or res.x is None:
                return None
            if np.all(np.abs(res.x - np.rint(res.x)) < 1e-9):
                break
        found: dict[int, list[int]] = {t: list(tm) for t, tm in teams.items()
                                       if problem.fixed_team[t] is not None}
        for j in np.flatnonzero(res.x > 0.5):
            r, t = pairs[int(j)]
            found.setdefault(t, []).append(r)
        out = {t: tuple(sorted(rs)) for t, rs in found.items()}
        problem.check(out)
        if exact_value(problem, out) != target:
            raise RuntimeError("internal error: tight-graph teams changed Eq. 6.8")
        return out

    for t in count_tasks:
        _fix_team(problem, t, state, query)
    return state.witness


def _tie_break(problem: AllocationProblem, model: _Model, counts: Sequence[int], robots: int,
               best: Teams, deadline: _Deadline) -> Teams:
    """The lexicographically largest assignment vector among the optimal allocations.

    Position by position in (task, robot) order, a position is fixed to 1 when some optimal
    allocation agreeing with everything fixed so far has it, else to 0; the current witness
    answers most positions for free, and one HiGHS query per block of lower robots settles the
    rest. Any allocation HiGHS returns is re-checked exactly; a better one than `best` restarts
    the search from it.
    """
    target = exact_value(problem, best)
    lb = np.zeros(model.n)
    ub = model.ub.copy()
    col = {pair: j for j, pair in enumerate(model.pairs)}
    state = _TieSearch(dict(best), lb, ub, col)

    def rows() -> list[LinearConstraint]:
        return [*model.count_rows(counts, robots),
                LinearConstraint(model.value.reshape(1, -1), target - 0.5, np.inf)]

    def query(extra: list[LinearConstraint], objective: NDArray[np.float64]) -> Teams | None:
        res = model.solve(objective, [*rows(), *extra], deadline, binary_x=True, lb=lb, ub=ub)
        if res.status == 1:
            raise _TimeUp(state.witness, "time limit while breaking ties; the allocation is "
                          "optimal under Eq. 6.8 but the robot-order tie-break is unproven",
                          target, rank_key(problem, state.witness)[:3])
        if res.infeasible or res.x is None:
            return None
        if res.status != 0:
            raise RuntimeError(f"HiGHS failed while breaking ties (status {res.status})")
        found = model.teams_from_x(res.x)
        problem.check(found)
        c2, r2 = _counts_of(problem, found)
        if c2 != list(counts) or r2 != robots:
            raise RuntimeError("internal error: tie-break left the optimal counts")
        value = exact_value(problem, found)
        if value < target:
            raise RuntimeError("internal error: tie-break left the optimal Eq. 6.8 value")
        if value > target:
            raise _Restart(found)
        return found

    for t in range(problem.n_tasks):
        if not problem.staffable[t]:
            continue
        yj = model.nx + t
        if t not in state.witness:
            ub_y = ub[yj]
            lb[yj] = 1.0
            found = query([], np.zeros(model.n))
            if found is None:
                lb[yj] = 0.0
                ub[yj] = 0.0
                for r in range(problem.n_robots):
                    if (r, t) in col:
                        ub[col[(r, t)]] = 0.0
                continue
            ub[yj] = ub_y
            state.witness = found
        lb[yj] = ub[yj] = 1.0
        if problem.fixed_team[t] is not None:
            state.used.update(state.witness[t])
            continue
        _fix_team(problem, t, state, lambda row, obj: query(
            [LinearConstraint(row.reshape(1, -1), 1.0, np.inf)], obj))
    return state.witness


class _Restart(Exception):
    def __init__(self, teams: Teams) -> None:
        super().__init__("better allocation found")
        self.teams = teams


# --------------------------------------------------------------------------- entry point


def solve(problem: AllocationProblem, *, seed: int | None = None,
          time_limit: float | None = None) -> Allocation:
    """The proven optimum under Rules I-VI, Eq. 6.8 and the robot-order tie-break.

    `time_limit` (seconds) bounds the whole solve; if it bites, the result has `optimal=False`,
    says which stage was cut in `status` and bounds the Eq. 6.8 shortfall in `gap` when known.
    `seed` is accepted for interface compatibility; the solver is deterministic.
    """
    del seed
    deadline = _Deadline(time_limit)
    try:
        teams, status = _solve(problem, deadline)
    except _TimeUp as stop:
        teams = stop.teams
        for baseline in (greedy_solve, auction_solve):  # never less than the cheap baselines
            fallback = baseline(problem).teams
            if rank_key(problem, fallback) > rank_key(problem, teams):
                teams = fallback
        gap = None
        if stop.bound is not None and stop.counts == rank_key(problem, teams)[:3]:
            gap = max(_units_to_rate(problem, stop.bound - exact_value(problem, teams)), 0.0)
        return make_allocation(problem, teams, solver="exact", optimal=False,
                               status=stop.status, seconds=deadline.elapsed(), gap=gap)
    return make_allocation(problem, teams, solver="exact", optimal=True, status=status,
                           seconds=deadline.elapsed())


def _solve(problem: AllocationProblem, deadline: _Deadline) -> tuple[Teams, str]:
    staffable = [t for t in range(problem.n_tasks) if problem.staffable[t]]
    if not staffable:
        return {}, "optimal: no task can be staffed above the threshold"
    if problem.lcm * problem.scale * max(problem.n_tasks, 1) > MAX_VALUE_UNITS:
        raise ValueError("team sizes too varied for exact Eq. 6.8 arithmetic at this "
                         "resolution; lower `decimals`")
    every = assign_teams(problem, staffable)
    if every is not None:
        cert = certify_teams(problem, every)
        lost = problem.n_tasks - len(staffable)
        allocated = ("every task allocated" if not lost else
                     f"every staffable task allocated ({lost} cannot be staffed)")
        if cert.unique:
            return every, f"optimal: {allocated}; assignment proven by exact duals"
        return (_tie_break_teams(problem, every, cert, deadline),
                f"optimal: {allocated}; exact duals; ties broken by robot order")
    if leaf_bound(problem) <= MAX_LEAVES:
        teams, leaves = best_teams(problem)
        return teams, f"optimal: enumerated {leaves} allocations in the tie-break's order"
    model = _Model(problem)
    start = _counts_with_value(model, deadline)
    if start is not None:
        counts, robots, tasks_on = start
        pinned = model.count_rows(counts, robots)
    else:
        counts, robots, _ = _best_counts(model, deadline)
        pinned = model.count_rows(counts, robots)
        res = model.solve(model.value, pinned, deadline)
        if not res.optimal:
            if res.status == 1 and res.tasks_on is not None:
                teams = assign_teams(problem, res.tasks_on) or {}
                raise _TimeUp(teams, "time limit in the Eq. 6.8 stage; not proven optimal",
                              res.bound, ((*counts,), sum(counts), robots))
            _require(res, "Eq. 6.8")
        assert res.tasks_on is not None
        tasks_on = res.tasks_on
    teams = _exact_teams(problem, tasks_on)
    excluded: list[list[int]] = [sorted(teams)]
    value = exact_value(problem, teams)
    tie = False
    for _ in range(MAX_ROUNDS):
        if sorted(teams) == staffable:
            break  # any other task set drops a task and so a Rule VI count
        cuts = [_no_good(model, ex) for ex in excluded]
        rival = model.solve(model.value, [*pinned, *cuts,
                                          LinearConstraint(model.value.reshape(1, -1),
                                                           value - 0.5, np.inf)], deadline)
        if rival.infeasible:
            break
        if rival.status == 1:
            bound = None if rival.bound is None else max(float(value), rival.bound)
            raise _TimeUp(teams, "time limit while proving the task set optimal", bound,
                          ((*counts,), sum(counts), robots))
        _require(rival, "certification")
        assert rival.tasks_on is not None
        other = _exact_teams(problem, rival.tasks_on)
        other_value = exact_value(problem, other)
        excluded.append(sorted(other))
        if other_value > value:
            teams, value = other, other_value  # HiGHS's tolerance hid it; prove again
        elif other_value == value:
            tie = True
            break
    else:
        raise RuntimeError("exact solver: certification did not converge")
    if tie:
        teams = _tie_break_loop(problem, model, counts, robots, teams, deadline)
        return teams, "optimal: ties between task sets broken by robot order"
    cert = certify_teams(problem, teams)
    if not cert.unique:
        return (_tie_break_teams(problem, teams, cert, deadline),
                "optimal: unique task set; ties between teams broken by robot order")
    return teams, "optimal: unique optimum"


def _exact_teams(problem: AllocationProblem, tasks_on: Sequence[int]) -> Teams:
    teams = assign_teams(problem, tasks_on)
    if teams is None:
        raise RuntimeError("internal error: HiGHS chose a task set that cannot be staffed")
    return teams


def _no_good(model: _Model, on: Sequence[int]) -> LinearConstraint:
    """sum_{t in on} (1 - y_t) + sum_{t not in on} y_t >= 1: any other task set."""
    row = np.zeros(model.n)
    inside = set(on)
    for t in range(model.p.n_tasks):
        row[model.nx + t] = -1.0 if t in inside else 1.0
    return LinearConstraint(row.reshape(1, -1), 1.0 - len(inside), np.inf)


def _tie_break_loop(problem: AllocationProblem, model: _Model, counts: Sequence[int],
                    robots: int, teams: Teams, deadline: _Deadline) -> Teams:
    for _ in range(MAX_ROUNDS):
        try:
            return _tie_break(problem, model, counts, robots, teams, deadline)
        except _Restart as better:
            teams = better.teams
    raise RuntimeError("exact solver: tie-break did not converge")
