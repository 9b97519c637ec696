"""Bounds on what an input file may ask for, so that no file can make a command run for minutes
or exhaust memory before it is even checked.

Each limit has a default and an environment variable that raises (or lowers) it; they are read
at every call, so a test or a shell can change them without restarting anything. The values and
what they cost are documented in docs/mission-format.md ("Input limits").
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from bnmrta.errors import InputError

#: Environment variables, one per limit.
FILE_BYTES_ENV = "BNMRTA_MAX_FILE_BYTES"
ROBOTS_ENV = "BNMRTA_MAX_ROBOTS"
TASKS_ENV = "BNMRTA_MAX_TASKS"
GRID_CELLS_ENV = "BNMRTA_MAX_GRID_CELLS"

#: YAML parsing holds about 75 bytes per byte of text: an 8 MiB mission takes ~0.6 GB and ~5 s
#: (JSON a fifth of that), about 90,000 robots written one per line.
DEFAULT_FILE_BYTES = 8 * 2**20
DEFAULT_ROBOTS = 100_000
DEFAULT_TASKS = 100_000
#: About 0.6 GB and 3 s for the planner's graph and one distance field (docs/mission-format.md).
DEFAULT_GRID_CELLS = 1_000_000


@dataclass(frozen=True)
class Limits:
    """The limits in force: bytes of one input file, robots and tasks of a mission, and lattice
    points of its planning grid."""

    file_bytes: int = DEFAULT_FILE_BYTES
    robots: int = DEFAULT_ROBOTS
    tasks: int = DEFAULT_TASKS
    grid_cells: int = DEFAULT_GRID_CELLS


def _from_env(name: str, default: int) -> int:
    raw = os.environ.get(name)
    if raw is None or raw.strip() == "":
        return default
    text = raw.strip().replace("_", "")
    if not (text.isascii() and text.isdigit()) or int(text) < 1:
        raise InputError(name, None, f"must be a positive whole number, not {raw!r}")
    return int(text)


def current_limits() -> Limits:
    """The defaults, overridden by the environment; a malformed variable is an `InputError`."""
    return Limits(file_bytes=_from_env(FILE_BYTES_ENV, DEFAULT_FILE_BYTES),
                  robots=_from_env(ROBOTS_ENV, DEFAULT_ROBOTS),
                  tasks=_from_env(TASKS_ENV, DEFAULT_TASKS),
                  grid_cells=_from_env(GRID_CELLS_ENV, DEFAULT_GRID_CELLS))


def over_limit(what: str, value: float, limit: int, env: str) -> str:
    """The message for a limit exceeded: the value, the limit and how to raise it."""
    shown = f"{value:,.0f}" if value < 1e18 else f"{value:.3g}"
    return (f"{shown} {what} is over the limit of {limit:,}; "
            f"raise it with the environment variable {env}")
