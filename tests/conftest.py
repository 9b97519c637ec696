"""Shared fixtures: paths to the shipped missions and the printed thesis tables."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
THESIS_RATES = Path(__file__).resolve().parent / "fixtures" / "thesis_rates"


def printed_table(name: str) -> tuple[list[str], dict[str, list[float]]]:
    """A printed rate table: (task ids, {robot id: row})."""
    with open(THESIS_RATES / f"table_{name}.csv", newline="") as f:
        rows = list(csv.reader(f))
    return rows[0][1:], {r[0]: [float(x) for x in r[1:]] for r in rows[1:]}


@pytest.fixture
def missions_dir() -> Path:
    return MISSIONS
