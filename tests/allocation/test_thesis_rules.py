"""Which printed tables each rule of the order decides (docs/reproducing.md §3.4)."""

from __future__ import annotations

from bnmrta.allocation import exact

from .conftest import thesis_problem
from .test_thesis_tables import EXPECTED


def test_without_rule_vi_four_printed_tables_change() -> None:
    """With every task at one priority, Rule V's "more robots" picks other allocations."""
    changed = [t for t in sorted(EXPECTED)
               if exact.solve(thesis_problem(t, priorities=False)).assignments != EXPECTED[t]]
    assert changed == ["8_14", "8_15", "9_10", "9_7"]
