"""The Selection Stage (thesis Sec. 6.6): pick the allocation from the success-rate matrix.

Every solver has the signature `solve(problem, *, seed=..., time_limit=...) -> Allocation` and
obeys Rules I-III; only `exact` (and `brute`, for tiny instances) proves the whole order. The
registry `SOLVERS` lives in `bnmrta.allocation.solvers`; this package only re-exports, so no
module of the package imports the package itself.
"""

from bnmrta.allocation.exact import assign_teams, certify_teams
from bnmrta.allocation.problem import AllocationProblem, read_rates_csv
from bnmrta.allocation.result import Allocation, rank_key, tie_vector
from bnmrta.allocation.solvers import SOLVERS, Solver, solve, solve_exact

__all__ = ["SOLVERS", "Allocation", "AllocationProblem", "Solver", "assign_teams",
           "certify_teams", "rank_key", "read_rates_csv", "solve", "solve_exact", "tie_vector"]
