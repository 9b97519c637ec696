"""The genetic algorithm the thesis proposes for the Selection Stage (Sec. 6.6).

A chromosome gives each robot a task or none. Decoding repairs it into an allocation that obeys
Rules I-III: genes on ineligible pairs are cleared, a count task with more volunteers keeps its
k best (lower robot on equal rates), a count task with fewer, or an `all:` task missing a member,
is dropped. Fitness is the full order of `result.rank_key` without the tie-break (Rule VI counts,
tasks, robots, Eq. 6.8 in integers), compared as tuples, so no weights are needed. Tournament
selection, uniform crossover, per-gene mutation to a random eligible task or none, and elitism.
The thesis does not say how the population starts; this one is seeded as GAs for assignment
usually are: the greedy allocation, a few randomised greedy constructions (tasks in random order
within each priority level, each taking a random one of its best free teams), and random
chromosomes for diversity. With elitism the GA is therefore never worse than `greedy`.
Deterministic for a seed; runs until `time_limit` (or `generations`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from bnmrta.allocation._common import Clock, best_team
from bnmrta.allocation.greedy import solve as greedy_solve
from bnmrta.allocation.problem import AllocationProblem
from bnmrta.allocation.result import Allocation, make_allocation

Genes = NDArray[np.int64]
Fitness = tuple[tuple[int, ...], int, int, int]

POPULATION = 40
GENERATIONS = 200
ELITE = 2
CONSTRUCTED = 6


class _Decoder:
    """Vectorised repair and fitness of one chromosome."""

    def __init__(self, problem: AllocationProblem) -> None:
        self.p = problem
        n_r = problem.n_robots
        self.choices = [np.concatenate([[-1], np.flatnonzero(problem.eligible[r])]).astype(
            np.int64) for r in range(n_r)]
        self.k = np.array(problem.team_size, dtype=np.int64)
        self.is_fixed = np.array([f is not None for f in problem.fixed_team], dtype=np.bool_)
        self.per = np.array([problem.lcm // k if k else 0 for k in problem.team_size],
                            dtype=np.int64)
        level_of = {p: i for i, p in enumerate(problem.levels)}
        self.level = np.array([level_of[p] for p in problem.priority], dtype=np.int64)
        self.robots = np.arange(n_r)

    def repair(self, genes: Genes) -> Genes:
        p = self.p
        g = genes.copy()
        on = g >= 0
        on[on] = p.eligible[self.robots[on], g[on]]
        g[~on] = -1
        idx = np.flatnonzero(on)
        if len(idx) == 0:
            return g
        tasks = g[idx]
        order = np.lexsort((idx, -p.q[idx, tasks], tasks))
        idx, tasks = idx[order], tasks[order]
        start = np.searchsorted(tasks, tasks, side="left")
        rank = np.arange(len(tasks)) - start
        over = rank >= self.k[tasks]
        g[idx[over]] = -1
        counts = np.bincount(tasks[~over], minlength=p.n_tasks)
        short = counts < self.k
        g[(g >= 0) & short[np.maximum(g, 0)]] = -1
        return g

    def fitness(self, g: Genes) -> Fitness:
        p = self.p
        on = g >= 0
        counts = np.bincount(g[on], minlength=p.n_tasks)
        allocated = counts > 0
        levels = np.bincount(self.level[allocated], minlength=len(p.levels))
        value = int((p.q[self.robots[on], g[on]] * self.per[g[on]]).sum())
        return (tuple(int(c) for c in levels), int(allocated.sum()), int(on.sum()), value)

    def teams(self, g: Genes) -> dict[int, tuple[int, ...]]:
        out: dict[int, list[int]] = {}
        for r in np.flatnonzero(g >= 0):
            out.setdefault(int(g[r]), []).append(int(r))
        return {t: tuple(rs) for t, rs in out.items()}

    def random(self, rng: np.random.Generator) -> Genes:
        return np.array([c[rng.integers(len(c))] for c in self.choices], dtype=np.int64)

    def genes(self, teams: dict[int, tuple[int, ...]]) -> Genes:
        g = np.full(self.p.n_robots, -1, dtype=np.int64)
        for t, team in teams.items():
            g[list(team)] = t
        return g

    def constructed(self, rng: np.random.Generator) -> Genes:
        """Randomised greedy: random task order per level, a random member of the best few."""
        p = self.p
        free = np.ones(p.n_robots, dtype=np.bool_)
        g = np.full(p.n_robots, -1, dtype=np.int64)
        for level in p.levels:
            tasks = [t for t in range(p.n_tasks) if p.priority[t] == level]
            for t in rng.permutation(tasks):
                team = best_team(p, int(t), free)
                if team is None:
                    continue
                if p.fixed_team[t] is None and rng.random() < 0.5:
                    spare = np.flatnonzero(free & p.eligible[:, t])
                    if len(spare) > len(team):  # swap one member for a random spare robot
                        out = int(rng.integers(len(team)))
                        others = [int(r) for r in spare if int(r) not in team]
                        team = (*team[:out], others[int(rng.integers(len(others)))],
                                *team[out + 1:])
                g[list(team)] = t
                free[list(team)] = False
        return g


def solve(problem: AllocationProblem, *, seed: int | None = 0,
          time_limit: float | None = None, population: int = POPULATION,
          generations: int | None = None) -> Allocation:
    """Evolve for `time_limit` seconds (or `generations`, 200 when neither is given)."""
    clock = Clock(time_limit)
    if generations is None and time_limit is None:
        generations = GENERATIONS
    rng = np.random.default_rng(seed)
    dec = _Decoder(problem)
    n_r = problem.n_robots
    pop = [dec.genes(greedy_solve(problem).teams)]
    while len(pop) < population:
        made = len(pop) <= CONSTRUCTED and not clock.expired()
        pop.append(dec.repair(dec.constructed(rng) if made else dec.random(rng)))
    fit = [dec.fitness(g) for g in pop]
    gen = 0
    rate = min(1.0, 2.0 / max(n_r, 1))
    while n_r and (generations is None or gen < generations) and not clock.expired():
        gen += 1
        ranked = sorted(range(population), key=lambda i: fit[i], reverse=True)
        nxt = [pop[i] for i in ranked[:ELITE]]
        nfit = [fit[i] for i in ranked[:ELITE]]
        while len(nxt) < population:
            a, b = (_tournament(rng, fit) for _ in range(2))
            mask = rng.random(n_r) < 0.5
            child = np.where(mask, pop[a], pop[b])
            mutate = np.flatnonzero(rng.random(n_r) < rate)
            for r in mutate:
                c = dec.choices[r]
                child[r] = c[rng.integers(len(c))]
            child = dec.repair(child)
            nxt.append(child)
            nfit.append(dec.fitness(child))
        pop, fit = nxt, nfit
    best = max(range(population), key=lambda i: fit[i])
    return make_allocation(problem, dec.teams(pop[best]), solver="ga", optimal=False,
                           status=f"heuristic: genetic algorithm, {gen} generations",
                           seconds=clock.elapsed())


def _tournament(rng: np.random.Generator, fit: list[Fitness]) -> int:
    i, j = (int(x) for x in rng.integers(len(fit), size=2))
    return i if fit[i] >= fit[j] else j
