"""Sequential single-item auction: the thesis's announcement, submission and selection stages
run one task at a time, as a plain auction-based MRTA would (Sec. 6.6 contrasts the two).

Tasks are auctioned in priority order, then task order. Every free robot whose rate exceeds the
threshold bids it (submission); the auctioneer gives an SR task to the highest bidder, an MR task
to its k highest bidders if at least k bid, and an `all:` task to its team if all of it bids
(selection). Equal bids go to the lower robot. Rules I-III hold by construction.
"""

from __future__ import annotations

import numpy as np

from bnmrta.allocation._common import Clock, best_team
from bnmrta.allocation.problem import AllocationProblem
from bnmrta.allocation.result import Allocation, make_allocation


def solve(problem: AllocationProblem, *, seed: int | None = None,
          time_limit: float | None = None) -> Allocation:
    """Deterministic; `seed` is unused. Stops announcing when `time_limit` runs out."""
    del seed
    clock = Clock(time_limit)
    free = np.ones(problem.n_robots, dtype=np.bool_)
    teams: dict[int, tuple[int, ...]] = {}
    order = sorted(range(problem.n_tasks), key=lambda t: (problem.priority[t], t))
    complete = True
    for t in order:
        if clock.expired():
            complete = False
            break
        team = best_team(problem, t, free)  # the winning bids among the submitted ones
        if team is not None:
            teams[t] = team
            free[list(team)] = False
    status = "heuristic: sequential single-item auction"
    if not complete:
        status += " (stopped at the time limit)"
    return make_allocation(problem, teams, solver="auction", optimal=False, status=status,
                           seconds=clock.elapsed())
