"""The Selection Stage (thesis Sec. 6.6): pick the allocation from the success-rate matrix.

Every solver has the signature `solve(problem, *, seed=..., time_limit=...) -> Allocation` and
obeys Rules I-III; only `exact` (and `brute`, for tiny instances) proves the whole order.
"""

from collections.abc import Callable

from bnmrta.allocation import auction, brute, cbba, exact, ga, greedy
from bnmrta.allocation.exact import assign_teams, certify_teams
from bnmrta.allocation.problem import AllocationProblem, read_rates_csv
from bnmrta.allocation.result import Allocation, rank_key, tie_vector

Solver = Callable[..., Allocation]

#: The solvers by the name the CLI's `--solver` takes.
SOLVERS: dict[str, Solver] = {
    "exact": exact.solve,
    "ga": ga.solve,
    "greedy": greedy.solve,
    "auction": auction.solve,
    "cbba": cbba.solve,
    "brute": brute.solve,
}

solve_exact = exact.solve


def solve(problem: AllocationProblem, solver: str = "exact", *, seed: int | None = 0,
          time_limit: float | None = None) -> Allocation:
    """Run the named solver (see `SOLVERS`)."""
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
    return SOLVERS[solver](problem, seed=seed, time_limit=time_limit)


__all__ = ["SOLVERS", "Allocation", "AllocationProblem", "Solver", "assign_teams",
           "certify_teams", "rank_key", "read_rates_csv", "solve", "solve_exact", "tie_vector"]
