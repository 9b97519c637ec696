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
    """Run the named solver (see `SOLVERS`).

    Greedy gives each task to its best robot in turn; the exact solver finds the better
    swap (Eq. 6.8: 0.8 + 0.85 against 0.9 + 0.1):

    >>> p = AllocationProblem.build(["R1", "R2"], ["T1", "T2"], [[0.9, 0.8], [0.85, 0.1]])
    >>> SOLVERS["greedy"](p).assignments
    {'T1': ('R1',), 'T2': ('R2',)}
    >>> best = solve(p)
    >>> best.assignments, round(best.objective, 6), best.optimal
    ({'T1': ('R2',), 'T2': ('R1',)}, 1.65, True)
    >>> SOLVERS["exact"](p).assignments == best.assignments     # the default solver
    True
    >>> solve(p, "simplex")
    Traceback (most recent call last):
    ...
    ValueError: unknown solver 'simplex'; choose one of exact, ga, greedy, auction, cbba, brute
    """
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
    return SOLVERS[solver](problem, seed=seed, time_limit=time_limit)
