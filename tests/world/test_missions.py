"""The Chapter 9/10 mission files: a consistent map, and the printed first MRTA processes."""

from __future__ import annotations

import csv
import importlib.util
import math
from types import ModuleType

import numpy as np
import pytest

from bnmrta.core.domain import Mission
from bnmrta.core.inference import success_rate_matrix
from bnmrta.core.tables import cost_bin
from bnmrta.io.mission_file import load_mission
from bnmrta.io.tables_file import UnnormalisedTablesWarning, load_tables
from bnmrta.rates import mission_rates
from bnmrta.world.geometry import contains
from bnmrta.world.grid import Grid, mission_grid
from bnmrta.world.sim import World
from bnmrta.world.travel import travel_seconds

from .conftest import FIXTURES, MISSIONS, ROOT, Loop

CH9 = ("ch9_search_and_rescue", "ch9_failing_robot", "ch9_unknown_obstacle", "ch10_trained")
SAFE = ((2, 35), (50, 2), (28, 53))
GATHERING = (35, 2)

pytestmark = pytest.mark.filterwarnings("ignore", category=UnnormalisedTablesWarning)


def load(name: str) -> Mission:
    return load_mission(MISSIONS / f"{name}.yaml")


def printed(name: str) -> tuple[list[str], dict[str, list[float]]]:
    with open(FIXTURES / f"table_{name}.csv", newline="") as f:
        rows = list(csv.reader(f))
    return rows[0][1:], {r[0]: [float(x) for x in r[1:]] for r in rows[1:]}


def readback_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("readback_costs",
                                                  ROOT / "scripts" / "readback_costs.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ---------------------------------------------------------------- the map
@pytest.mark.parametrize("name", CH9)
def test_map_follows_sec_9_1_and_is_consistent(name: str) -> None:
    m = load(name)
    assert m.map is not None and m.map.bounds == ((0, 0), (65, 60))
    boxes = m.map.obstacles
    sizes = {tuple(sorted((b.max[0] - b.min[0], b.max[1] - b.min[1]))) for b in boxes}
    assert sizes <= {(3.0, 12.0), (3.0, 6.0)}      # red 12 x 3 and blue 6 x 3, either way
    assert sum(b.known for b in boxes) >= 10
    points = [r.position for r in m.robots] + [t.target for t in m.tasks] + list(SAFE) + [
        GATHERING]
    for p in points:
        for b in boxes:
            assert not contains(b, p, margin=1.0), (p, b)
    # the robots start outside the wreck (the box around its obstacles)
    lo = (min(b.min[0] for b in boxes), min(b.min[1] for b in boxes))
    hi = (max(b.max[0] for b in boxes), max(b.max[1] for b in boxes))
    for r in m.robots:
        assert not (lo[0] <= r.position[0] <= hi[0] and lo[1] <= r.position[1] <= hi[1]), r.id
    # every task is reachable from every start, also with the unknown obstacles in place
    truth = Grid(m.map)
    truth.add_obstacles(boxes)
    for t in m.tasks:
        d = truth.distances([r.position for r in m.robots], t.target)
        assert np.isfinite(d).all(), t.id
        if t.deliver_to is not None:
            assert math.isfinite(truth.distance(t.target, t.deliver_to)), t.id


def test_tasks_and_targets_follow_tables_9_1_and_9_2() -> None:
    m = load("ch9_search_and_rescue")
    assert m.system.kind == "distributed" and m.threshold == 0.05
    assert [r.position for r in m.robots] == [(10, 5), (55, 5), (60, 20), (20, 50), (5, 15),
                                              (60, 45)]
    assert [t.id for t in m.released_at_start] == ["T1", "T3", "T5", "T7"]
    assert {t.id: t.release for t in m.tasks if not t.at_start} == {
        "T2": ("found:T1",), "T4": ("found:T3",), "T6": ("found:T5",)}
    assert tuple(m.task(t).deliver_to for t in ("T2", "T4", "T6")) == SAFE
    assert str(m.task("T7").robots) == "all:camera" and m.task("T7").priority == "low"
    assert all(m.task(t).work_time == 3 for t in ("T1", "T3", "T5"))
    world = World(m, Loop())
    assert world.target_positions() == {"T1": (20.0, 35.0), "T5": (45.0, 35.0)}  # none at T3


def test_planned_paths_on_the_map_are_driveable_in_the_world() -> None:
    """The world's obstacles and the planner's agree: every start-to-target path drives."""
    m = load("ch9_search_and_rescue")
    grid = mission_grid(m)
    for r in m.robots:
        for goal in {t.target for t in m.tasks}:
            loop = Loop()
            w = World(m, loop)
            out: list[bool] = []
            w.hardware(r.id).drive(grid.path(r.position, goal), out.append)
            loop.run()
            assert out == [True] and w.pose(r.id) == goal, (r.id, goal)


def test_the_planner_on_the_map_gives_the_read_back_bins() -> None:
    """The map was laid out so that its planned costs fall in the printed bins: the `costs:`
    overrides only pin each time to the middle of the bin the planner already gives."""
    m = load("ch9_search_and_rescue")
    plain = m.model_copy(update={"costs": {}})
    grid = mission_grid(plain)
    for rid, row in m.costs.items():
        for tid, seconds in row.items():
            planned = travel_seconds(plain, grid, [m.robot(rid)], [m.task(tid)])[0, 0]
            assert cost_bin(planned) == cost_bin(seconds), (rid, tid, planned, seconds)


# ---------------------------------------------------------------- the printed tables
@pytest.mark.parametrize("name", ["ch9_search_and_rescue", "ch9_failing_robot",
                                  "ch9_unknown_obstacle"])
def test_first_mrta_process_is_table_9_3(name: str) -> None:
    rt = mission_rates(load(name))
    tasks, rows = printed("9_3")
    assert list(rt.tasks) == tasks
    for i, rid in enumerate(rt.robots):
        assert np.round(rt.rates[i], 6).tolist() == rows[rid], rid


def test_first_mrta_process_after_training_is_table_10_11() -> None:
    m = load("ch10_trained")
    assert m.cpts == "thesis-trained"
    rt = mission_rates(m)
    tasks, rows = printed("10_11")
    assert list(rt.tasks) == tasks
    np.testing.assert_allclose(rt.rates, np.array([rows[r] for r in rt.robots]), rtol=0,
                               atol=1e-9)


def test_failing_robot_row_of_table_9_6() -> None:
    """Robot 2 failed: only its driving changes (Table 6.9); camera and sensor stay nominal."""
    m = load("ch9_failing_robot")
    assert [(f.at, f.kind, f.robot) for f in m.faults] == [(5.0, "robot_failure", "R2")]
    failed = m.model_copy(update={"robots": tuple(
        r.model_copy(update={"failed": r.id == "R2"}) for r in m.robots)})
    rt = mission_rates(failed)
    tasks, rows = printed("9_6")
    got = dict(zip(rt.tasks, rt.rates[rt.robots.index("R2")], strict=True))
    want = dict(zip(tasks, rows["R2"], strict=True))
    # with its start costs Tasks 1, 3 and 7 reproduce; Task 5 is one bin nearer in Table 9.6
    # (Robot 2 had set off towards Task 3, whose route passes Task 5's side)
    for t in ("T1", "T3", "T7"):
        assert round(float(got[t]), 6) == want[t], t
    assert round(float(got["T5"]), 6) == 0.012665 != want["T5"]
    r2 = failed.robot("R2")
    ts = load_tables("thesis-as-run")
    moved = m.costs["R2"]["T5"] - 3.0
    t5 = success_rate_matrix([r2], [m.task("T5")], ts, np.array([[moved]]))[0, 0]
    assert round(float(t5), 6) == want["T5"] == 0.014729
    # failing the camera or the sensor as well would not give the printed row
    for extra in (("camera",), ("sensor",)):
        r = r2.model_copy(update={"failed_skills": extra})
        t1 = success_rate_matrix([r], [m.task("T1")], ts, np.array([[m.costs["R2"]["T1"]]]))
        assert round(float(t1[0, 0]), 6) != want["T1"]


def test_costs_are_the_read_back_bins() -> None:
    script = readback_script()
    for mission, table in (("ch9_search_and_rescue", "9_3"), ("ch10_trained", "10_11")):
        m = load(mission)
        bins = script.readback(m, table)
        for rid, row in bins.items():
            for tid, b in row.items():
                assert b == [int(cost_bin(m.costs[rid][tid]))], (mission, rid, tid)
                assert m.costs[rid][tid] == b[0] * 3 + 1.5


def test_every_printed_ch9_ch10_entry_has_a_bin(capsys: pytest.CaptureFixture[str]) -> None:
    script = readback_script()
    assert script.main([]) == 0
    out = capsys.readouterr().out
    assert "0 entries match no bin" in out and "Table 9.10" in out and "Table 10.13" in out


# ---------------------------------------------------------------- Sec. 9.5
def test_unknown_obstacle_lengthens_robot_2s_route_to_task_3() -> None:
    m = load("ch9_unknown_obstacle")
    assert m.map is not None
    hidden = [b for b in m.map.obstacles if not b.known]
    assert len(hidden) == 1
    known = mission_grid(m)                        # what the robots plan with at the start
    truth = mission_grid(m)
    truth.add_obstacles(hidden)
    r2, t3 = m.robot("R2").position, m.task("T3").target
    before, after = known.distance(r2, t3), truth.distance(r2, t3)
    assert (round(before, 1), round(after, 1)) == (35.5, 54.6)
    # as in Table 9.9: Robot 6's cost to Task 7 one bin up, Robot 3's from Task 5 three
    t7 = m.task("T7").target
    assert [int(cost_bin(g.distance(m.robot("R6").position, t7) / 2)) for g in (known, truth)] \
        == [9, 10]
    assert [int(cost_bin(g.distance(m.task("T5").target, t7) / 2)) for g in (known, truth)] \
        == [6, 9]
    # driving the planned route without sensing runs into it
    loop = Loop()
    w = World(m, loop)
    out: list[bool] = []
    w.hardware("R2").drive(known.path(r2, t3), out.append)
    loop.run()
    assert out == [False] and [e.kind for e in w.events] == ["blocked"]
    # the other ch9 missions do not have it
    assert all(b.known for b in load("ch9_search_and_rescue").map.obstacles)  # type: ignore


def test_ch8_abnormal_is_ch8_distributed_with_robot_6_failing() -> None:
    base, ab = load("ch8_distributed"), load("ch8_abnormal")
    assert ab.robots == base.robots and ab.system == base.system and ab.map == base.map
    assert ab.cpts == base.cpts == "thesis-as-run"
    for t in base.tasks:         # as Sec. 8.5, but Tasks 5/6 follow Tasks 1/2 (Table 8.15)
        want = ("completed:T1", "completed:T2") if t.id in ("T5", "T6") else t.release
        assert ab.task(t.id) == t.model_copy(update={"release": want})
    assert [(f.at, f.kind, f.robot) for f in ab.faults] == [(4.0, "robot_failure", "R6")]
    loop = Loop()
    w = World(ab, loop)
    out: list[bool] = []
    w.hardware("R6").drive(mission_grid(ab).path((0, 10), (20, 0)), out.append)   # Task 3
    loop.run()
    assert out == [False] and not w.alive("R6") and w.condition_of("R6", "driving") == 0.001
    assert loop.now() == 4.0
