"""bnmrta: multi-robot task allocation with task Bayesian networks.

Robots bid the success rate of every open task, computed exactly from each task's Bayesian
network; the allocator returns the proven-optimal allocation under the thesis's rules.
"""

__version__ = "0.1.0"


def compiled() -> bool:
    """Whether this install is the compiled build (`setup.py`, `docs/compiled.md`): its
    simulation runtime is then a C extension module instead of plain Python."""
    from bnmrta.runtime import sim

    return not sim.__file__.endswith(".py")
