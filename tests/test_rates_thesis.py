"""Chapter 8's printed success rates, to the printed six digits, from the shipped missions.

Entries whose robot positions are known: everyone at the start (Tables 8.5, 8.8, 8.11), the
robots not under way in the second process and after Robot 6 failed, everyone at their last
target in the third process. Robots under way at an unknown point are left out.
"""

from __future__ import annotations

import warnings

import pytest

from bnmrta.core.domain import Mission, Point
from bnmrta.io.mission_file import load_mission
from bnmrta.rates import mission_rates
from tests.conftest import MISSIONS, printed_table

AT_TARGETS_CD: dict[str, Point] = {"R2": (0, -10), "R3": (20, 20), "R4": (-20, 0),
                                   "R5": (-20, 0), "R6": (20, 0)}
AT_TARGETS_DIST: dict[str, Point] = {"R1": (0, -20), "R3": (20, 20), "R4": (-20, 0),
                                     "R5": (-20, 0), "R6": (20, 0)}
STILL = ["R1", "R2", "R4", "R5"]
ALL = ["R1", "R2", "R3", "R4", "R5", "R6"]

# table, mission, moved robots' positions, failed robots, rows whose positions are known
CASES = [
    ("8_5", "ch8_centralized", {}, (), ALL),
    ("8_8", "ch8_decentralized", {}, (), ALL),
    ("8_11", "ch8_distributed", {}, (), ALL),
    ("8_6", "ch8_centralized", {}, (), STILL),
    ("8_9", "ch8_decentralized", {}, (), STILL),
    ("8_12", "ch8_distributed", {}, (), STILL),
    ("8_7", "ch8_centralized", AT_TARGETS_CD, (), ALL),
    ("8_10", "ch8_decentralized", AT_TARGETS_CD, (), ALL),
    ("8_13", "ch8_distributed", AT_TARGETS_DIST, (), ALL),
    ("8_14", "ch8_distributed", {}, ("R6",), STILL),
    ("8_15", "ch8_distributed", {"R1": (0, -20), "R3": (20, 20)}, ("R6",),
     ["R1", "R2", "R3", "R5"]),
    ("8_16", "ch8_distributed", {"R3": (20, 20), "R4": (20, 0)}, ("R6",), ["R3", "R4"]),
]


def _mission(name: str, moved: dict[str, Point], failed: tuple[str, ...]) -> Mission:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_mission(MISSIONS / f"{name}.yaml")
    robots = tuple(r.model_copy(update={"position": moved.get(r.id, r.position),
                                        "failed": r.id in failed}) for r in m.robots)
    return m.model_copy(update={"robots": robots})


@pytest.mark.parametrize(("table", "mission", "moved", "failed", "rows"), CASES,
                         ids=[c[0] for c in CASES])
def test_printed_chapter8_rates(table: str, mission: str, moved: dict[str, Point],
                                failed: tuple[str, ...], rows: list[str]) -> None:
    tasks, printed = printed_table(table)
    m = _mission(mission, moved, failed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rt = mission_rates(m, [m.task(t) for t in tasks])
    for r in rows:
        got = [round(float(v), 6) for v in rt.rates[rt.robots.index(r)]]
        assert got == printed[r], f"Table {table}, {r}"


def test_entry_count_covers_the_known_positions() -> None:
    n = sum(len(printed_table(c[0])[0]) * len(c[4]) for c in CASES)
    assert n == 156


def test_expert_tables_are_normalised_and_differ_from_the_printed_values() -> None:
    """The default tables are the correct, normalised ones; only thesis-as-run gives print."""
    m = _mission("ch8_distributed", {}, ()).model_copy(update={"cpts": "expert"})
    rt = mission_rates(m)
    _, printed = printed_table("8_11")
    assert rt.rates[2, 0] == pytest.approx(0.44994182103, abs=1e-10)
    assert abs(rt.rates[2, 0] - printed["R3"][0]) > 0.2
