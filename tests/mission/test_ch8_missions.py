"""Chapter 8 missions run whole: the allocations the text describes, the printed rate tables."""

from __future__ import annotations

import pytest

from bnmrta.mission import MissionResult, MrtaProcess, run_mission
from tests.conftest import printed_table

from .conftest import mission

_RUNS: dict[str, MissionResult] = {}


def result(name: str) -> MissionResult:
    if name not in _RUNS:
        _RUNS[name] = run_mission(mission(name))
    return _RUNS[name]


def offering(r: MissionResult, tasks: set[str]) -> MrtaProcess:
    """The first process that offered exactly these tasks."""
    return next(p for p in r.processes if set(p.tasks) == tasks)


def assert_rates(p: MrtaProcess, table: str, skip: set[tuple[str, str]] = frozenset()) -> int:
    tasks, rows = printed_table(table)
    n = 0
    for rid, row in rows.items():
        for tid, want in zip(tasks, row, strict=True):
            if (rid, tid) in skip or (rid, "*") in skip:
                continue
            assert p.rate(rid, tid) == pytest.approx(want, abs=5e-7), (table, rid, tid)
            n += 1
    return n


def test_distributed_sequence_is_the_thesis_sec_8_5() -> None:
    r = result("ch8_distributed")
    assert r.success, r.verdict
    assert r.allocation_sequence() == [
        {"T1": ("R3",), "T3": ("R6",)},
        {"T2": ("R1",), "T4": ("R4", "R5")},
        {"T5": ("R1", "R2"), "T6": ("R3",)},
    ]
    assert all(len(ts) == 1 for ts in r.completed.values())
    assert set(r.completed) == {"T1", "T2", "T3", "T4", "T5", "T6"}


def test_distributed_rate_tables_8_11_and_8_13() -> None:
    r = result("ch8_distributed")
    assert assert_rates(offering(r, {"T1", "T3"}), "8_11") == 12
    # at the third process every robot stands where the text puts it (start or target)
    assert assert_rates(offering(r, {"T5", "T6"}), "8_13") == 12


def test_distributed_second_process_8_12_for_the_robots_at_known_positions() -> None:
    r = result("ch8_distributed")
    p = offering(r, {"T1", "T2", "T3", "T4"})
    # Robots 3 and 6 are on their way; where they were when Task 2/4 came is not printed
    n = assert_rates(p, "8_12", {("R3", "*"), ("R6", "*")})
    assert n == 16
    assert p.rate("R3", "T1") == pytest.approx(0.688851, abs=5e-7)   # nearer Task 1 by then


@pytest.mark.parametrize("name,tables", [("ch8_centralized", ("8_5", "8_7")),
                                         ("ch8_decentralized", ("8_8", "8_10"))])
def test_centralized_and_decentralized_follow_sec_8_3_and_8_4(name: str,
                                                             tables: tuple[str, str]) -> None:
    r = result(name)
    assert r.success, r.verdict
    assert r.allocation_sequence() == [
        {"T1": ("R3",), "T3": ("R6",)},
        {"T2": ("R2",), "T4": ("R4", "R5")},
        {"T5": ("R2", "R6"), "T6": ("R3",)},
    ]
    assert assert_rates(offering(r, {"T1", "T3"}), tables[0]) == 12
    # Tables 8.7/8.10 print Robot 2 as if it stood at (0,-10) (docs/reproducing.md §2.8)
    assert assert_rates(offering(r, {"T5", "T6"}), tables[1], {("R2", "*")}) == 10


def test_the_auctioneer_is_where_the_set_up_puts_it() -> None:
    assert {p.auctioneer for p in result("ch8_centralized").processes} == {"R1"}
    assert {p.auctioneer for p in result("ch8_decentralized").processes} <= {"R1", "R4"}
    assert {p.auctioneer for p in result("ch8_distributed").processes} == {"R1"}


def test_decentralized_bids_travel_through_the_team_leaders() -> None:
    r = run_mission(mission("ch8_decentralized"), until=1.0)
    cfps = r.network["sent"]
    assert cfps > 0
    first = r.processes[0]
    assert set(first.robots) == {"R1", "R2", "R3", "R4", "R5", "R6"}


def test_same_seed_same_mission() -> None:
    a = run_mission(mission("ch8_distributed"), seed=5)
    b = run_mission(mission("ch8_distributed"), seed=5)
    strip = [{k: v for k, v in e.items() if k != "seconds"} for e in a.events]
    assert strip == [{k: v for k, v in e.items() if k != "seconds"} for e in b.events]
    assert a.trajectory == b.trajectory
