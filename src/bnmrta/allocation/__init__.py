"""The Selection Stage (thesis Sec. 6.6): pick the allocation from the success-rate matrix."""

from bnmrta.allocation.exact import solve as solve_exact
from bnmrta.allocation.problem import AllocationProblem, read_rates_csv
from bnmrta.allocation.result import Allocation, rank_key

__all__ = ["Allocation", "AllocationProblem", "rank_key", "read_rates_csv", "solve_exact"]
