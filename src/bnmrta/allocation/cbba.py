"""Consensus-Based Bundle Algorithm (Choi, Brunet and How, 2009) for SR instances.

Each robot's bundle holds at most one task (Rule I), so the bundle phase is: bid on the task
with the best score that beats its current winning bid. The consensus phase runs over a fully
connected network (every robot hears every bid each round): each task keeps its highest bid,
equal bids going to the lower robot, and outbid robots drop their task and bid again. Winning
bids only rise, so it terminates. The score is the priority level (highest level largest) plus
the rate, so a robot prefers any higher-priority task it can take; only eligible pairs (Rule III)
bid at all. MR and `all:` tasks are outside CBBA's model: they raise ValueError.
"""

from __future__ import annotations

import numpy as np

from bnmrta.allocation._common import Clock
from bnmrta.allocation.problem import AllocationProblem
from bnmrta.allocation.result import Allocation, make_allocation


def solve(problem: AllocationProblem, *, seed: int | None = None,
          time_limit: float | None = None) -> Allocation:
    """Deterministic; `seed` is unused. `time_limit` stops the rounds early (still feasible)."""
    del seed
    if not problem.is_single_robot:
        multi = [problem.tasks[t] for t in range(problem.n_tasks)
                 if problem.team_size[t] != 1 or problem.fixed_team[t] is not None]
        raise ValueError(f"CBBA handles SR tasks only; {', '.join(multi)} take several robots "
                         f"(use exact, ga, greedy or auction)")
    clock = Clock(time_limit)
    n_r, n_t = problem.n_robots, problem.n_tasks
    level_of = {p: i for i, p in enumerate(problem.levels)}
    bonus = np.array([len(problem.levels) - level_of[p] for p in problem.priority],
                     dtype=np.int64)
    # Integer scores keep the comparisons exact: level first, then the rate on its grid.
    score = np.where(problem.eligible, bonus[None, :] * (problem.scale + 1) + problem.q, -1)
    win_bid = np.full(n_t, -1, dtype=np.int64)
    winner = np.full(n_t, n_r, dtype=np.int64)  # n_r = nobody
    holding = np.full(n_r, -1, dtype=np.int64)
    rounds = 0
    stopped = False
    while True:
        if clock.expired():
            stopped = True
            break
        rounds += 1
        idle = np.flatnonzero(holding < 0)
        if len(idle) == 0:
            break
        # Bundle phase: each idle robot bids on its best task that it would win.
        s = score[idle]
        beats = (s > win_bid[None, :]) | ((s == win_bid[None, :]) & (s >= 0)
                                          & (idle[:, None] < winner[None, :]))
        beats &= s >= 0
        masked = np.where(beats, s, -1)
        best = masked.argmax(axis=1)
        bidding = masked[np.arange(len(idle)), best] >= 0
        if not bidding.any():
            break
        bidders, tasks = idle[bidding], best[bidding]
        bids = score[bidders, tasks]
        # Consensus phase: highest bid per task, lower robot on ties, against the holder.
        order = np.lexsort((bidders, -bids, tasks))
        bidders, tasks, bids = bidders[order], tasks[order], bids[order]
        first = np.ones(len(tasks), dtype=np.bool_)
        first[1:] = tasks[1:] != tasks[:-1]
        for r, t, b in zip(bidders[first], tasks[first], bids[first], strict=True):
            holder = int(winner[t])
            if b > win_bid[t] or (b == win_bid[t] and r < holder):
                if holder < n_r:
                    holding[holder] = -1  # outbid: drops the task, bids again next round
                win_bid[t], winner[t] = b, r
                holding[r] = t
    teams = {int(t): (int(winner[t]),) for t in range(n_t) if winner[t] < n_r}
    status = f"heuristic: CBBA converged in {rounds} rounds"
    if stopped:
        status = f"heuristic: CBBA stopped at the time limit after {rounds} rounds"
    return make_allocation(problem, teams, solver="cbba", optimal=False, status=status,
                           seconds=clock.elapsed())
