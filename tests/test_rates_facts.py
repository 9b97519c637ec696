"""Facts of docs/reproducing.md that no other test pins down on its own.

The closed form of the success rate with the thesis's H table (§2.1-2.2), octile against
Euclidean costs (§2.3), the battery column (§2.4), the MT coordinators (§2.5), the normalised
tables' distance from print (§2.2), truncation in Tables 9.10/9.11 (§2.10), Table 10.8 (§4.7).
"""

from __future__ import annotations

import importlib.util
import math
import warnings
from types import ModuleType

import numpy as np
import pytest

from bnmrta.core.domain import Mission, Robot, Task
from bnmrta.core.inference import success_rate_matrix
from bnmrta.core.tables import battery_bin, expert_tables, thesis_as_run_tables
from bnmrta.io.mission_file import load_mission
from bnmrta.io.tables_file import load_tables, mission_tables
from bnmrta.rates import mission_rates
from tests.conftest import MISSIONS, ROOT, printed_table
from tests.test_rates_thesis import CASES, _mission

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _load(name: str) -> Mission:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_mission(MISSIONS / f"{name}.yaml")


def _known_entries(travel: str) -> tuple[int, int, float]:
    """Over the Chapter 8 entries with known positions: how many there are, how many miss the
    print with `travel` costs ("octile" planner or "euclid"), and the largest distance from the
    print under the normalised expert tables."""
    n = wrong = 0
    worst = 0.0
    for table, mission, moved, failed, rows in CASES:
        tasks, printed = printed_table(table)
        m = _mission(mission, moved, failed)
        offered = [m.task(t) for t in tasks]
        if travel == "euclid":
            seconds = np.array([[math.dist(r.position, t.target) / r.speed + t.work_time
                                 for t in offered] for r in m.robots])
            rates = success_rate_matrix(m.robots, offered, mission_tables(m), seconds)
        else:
            rates = mission_rates(m, offered).rates
        normalised = mission_rates(m, offered, tables=expert_tables()).rates
        ids = [r.id for r in m.robots]
        for rid in rows:
            i = ids.index(rid)
            for j, want in enumerate(printed[rid]):
                n += 1
                wrong += round(float(rates[i, j]), 6) != want
                worst = max(worst, abs(float(normalised[i, j]) - want))
    return n, wrong, worst


def test_octile_costs_reproduce_chapter_8_and_euclidean_ones_do_not() -> None:
    assert _known_entries("octile")[:2] == (156, 0)
    n, wrong, worst = _known_entries("euclid")
    assert (n, wrong) == (156, 29)
    assert 0.21 < worst < 0.22          # the normalised tables, up to 0.21 off the print


def test_closed_form_with_the_thesis_h_table() -> None:
    """N / Den with Den = 1 - 0.9 pc [f (1-g) + (1-f) g]: ST, A=0, 3-6 s at 3-4 V."""
    robot = Robot(id="R1", skills=("driving", "camera"), battery=3.3, position=(0, 0))
    task = Task(id="T1", skills=("driving", "camera"), target=(0, 0))
    got = success_rate_matrix([robot], [task], thesis_as_run_tables(), np.array([[4.0]]))
    pc, f, g = 0.9, 0.9, 0.9 * 0.8 * 0.9 + 0.001 * (0.8 * 0.1 + 0.2 * 0.9) + 1e-4 * 0.2 * 0.1
    num = pc * (0.9 * f * g + 0.01 * f * (1 - g) + 0.01 * (1 - f) * g
                + 0.001 * (1 - f) * (1 - g))
    den = 1 - 0.9 * pc * (f * (1 - g) + (1 - f) * g)
    assert got[0, 0] == pytest.approx(num / den, abs=1e-15)
    normalised = success_rate_matrix([robot], [task], expert_tables(), np.array([[4.0]]))
    assert normalised[0, 0] == pytest.approx(num, abs=1e-15)


@pytest.mark.parametrize("name", ["ch8_centralized", "ch8_decentralized", "ch8_distributed",
                                  "ch9_search_and_rescue"])
def test_every_thesis_robot_is_in_the_3_to_4_volt_bin(name: str) -> None:
    m = _load(name)
    assert battery_bin(np.array([r.battery for r in m.robots])).tolist() == [1] * 6


@pytest.mark.parametrize(("name", "coordinators"), [("ch8_centralized", {"R1"}),
                                                    ("ch8_decentralized", {"R1", "R4"}),
                                                    ("ch8_distributed", set())])
def test_coordinators_are_mt_robots_with_one_other_task(name: str,
                                                         coordinators: set[str]) -> None:
    m = _load(name)
    c = expert_tables().c
    for r in m.robots:
        mt = r.id in coordinators
        assert (r.type.value, r.a_state) == (("MT", 1) if mt else ("ST", 0)), r.id
        b = 1 if mt else 0
        assert c[r.a_state, b, 0] == (0.7 if mt else 0.9)


def _readback() -> ModuleType:
    spec = importlib.util.spec_from_file_location("readback_costs",
                                                  ROOT / "scripts" / "readback_costs.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_tables_9_10_and_9_11_truncate_three_values() -> None:
    """Every Chapter 9 entry matches its read-back bin when rounded, except three values that
    match only when cut after the sixth digit."""
    script = _readback()
    m = _load("ch9_search_and_rescue")
    cut: set[tuple[str, str, str, float]] = set()
    for name in [n for n in script.all_tables() if n.startswith("9_")]:
        _, printed = script.printed(name)
        failed = script.FAILED.get(name, ())
        robots = [r.model_copy(update={"failed": r.id in failed}) for r in m.robots]
        ts = script.table_set(name)
        for rid, row in script.readback(m, name).items():
            robot = next(r for r in robots if r.id == rid)
            for j, (tid, bins) in enumerate(row.items()):
                rate = success_rate_matrix([robot], [m.task(tid)], ts,
                                           np.array([[script.representative(bins[0])]]))
                if round(float(rate[0, 0]), 6) != printed[rid][j]:
                    cut.add((name, rid, tid, printed[rid][j]))
    assert cut == {("9_10", "R1", "T7", 0.516002), ("9_10", "R2", "T2", 0.004854),
                   ("9_10", "R2", "T7", 0.662590), ("9_11", "R2", "T2", 0.004854),
                   ("9_11", "R2", "T7", 0.662590)}


def test_table_10_8_prints_the_clamp_as_1e_15() -> None:
    g = load_tables("thesis-trained").g_for("T7", 2)
    assert g[0, 1, 1, 0] == 1e-16             # (C=Yes, K=Bad, M=Bad): printed 1e-15
