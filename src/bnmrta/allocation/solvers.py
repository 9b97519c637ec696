"""The solvers by name: the one place that imports every solver module.

It lives apart from the package's `__init__` so that no solver module has to import the package
(which imports the solvers) to find another one: the registry depends on the solvers, never the
other way round.
"""

from __future__ import annotations

from collections.abc import Callable

from bnmrta.allocation.auction import solve as auction_solve
from bnmrta.allocation.brute import solve as brute_solve
from bnmrta.allocation.cbba import solve as cbba_solve
from bnmrta.allocation.exact import solve as exact_solve
from bnmrta.allocation.ga import solve as ga_solve
from bnmrta.allocation.greedy import solve as greedy_solve
from bnmrta.allocation.problem import AllocationProblem
from bnmrta.allocation.result import Allocation

Solver = Callable[..., Allocation]

#: The solvers by the name the CLI's `--solver` takes.
SOLVERS: dict[str, Solver] = {
    "exact": exact_solve,
    "ga": ga_solve,
    "greedy": greedy_solve,
    "auction": auction_solve,
    "cbba": cbba_solve,
    "brute": brute_solve,
}

solve_exact = exact_solve


def solve(problem: AllocationProblem, solver: str = "exact", *, seed: int | None = 0,
          time_limit: float | None = None) -> Allocation:
    """Run the named solver (see `SOLVERS`)."""
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
    return SOLVERS[solver](problem, seed=seed, time_limit=time_limit)
