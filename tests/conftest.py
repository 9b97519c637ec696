"""Shared fixtures: paths to the shipped missions and the printed thesis tables."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
THESIS_RATES = Path(__file__).resolve().parent / "fixtures" / "thesis_rates"
#: Tests that run real processes against the wall clock. Under `pytest -n auto --dist loadgroup`
#: (`scripts/dev.py test`) they all go to one worker, one at a time as before, so two live teams
#: never share the cores' time slices while the other worker runs the CPU-bound tests.
WALL_CLOCK = pytest.mark.xdist_group("wall_clock")


def printed_table(name: str) -> tuple[list[str], dict[str, list[float]]]:
    """A printed rate table: (task ids, {robot id: row})."""
    with open(THESIS_RATES / f"table_{name}.csv", newline="") as f:
        rows = list(csv.reader(f))
    return rows[0][1:], {r[0]: [float(x) for x in r[1:]] for r in rows[1:]}


@pytest.fixture
def missions_dir() -> Path:
    return MISSIONS
