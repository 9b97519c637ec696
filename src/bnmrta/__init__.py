"""bnmrta: multi-robot task allocation with task Bayesian networks.

Robots bid the success rate of every open task, computed exactly from each task's Bayesian
network; the allocator returns the proven-optimal allocation under the thesis's rules.
"""

__version__ = "0.1.0"
