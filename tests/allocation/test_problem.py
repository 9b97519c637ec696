"""Building and validating allocation problems: clear errors, thesis CSVs, missions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bnmrta.allocation import AllocationProblem, exact, read_rates_csv
from bnmrta.core.domain import Mission, Robot, Task

from .conftest import table_text


def test_csv_reader_reads_the_thesis_layout() -> None:
    robots, tasks, rates = read_rates_csv(table_text("8_13"))
    assert robots == ("R1", "R2", "R3", "R4", "R5", "R6")
    assert tasks == ("T5", "T6")
    assert rates.shape == (6, 2)
    assert rates[1, 0] == 0.693208


@pytest.mark.parametrize(("text", "message"), [
    ("", "empty"),
    ("robots,T1\nR1,0.5\n", "header must be"),
    ("robot,T1,T1\nR1,0.5,0.5\n", "duplicate task id 'T1'"),
    ("robot,T1\nR1,0.5\nR1,0.4\n", "duplicate robot id 'R1'"),
    ("robot,T1,T2\nR1,0.5\n", "line 2: 2 cells"),
    ("robot,T1\nR1,abc\n", "robot R1, task T1: 'abc' is not a number"),
    # float() reads all of these; a rate table means none of them
    ("robot,T1\nR1,٠٫٥\n", "robot R1, task T1: '٠٫٥' is not a number"),
    ("robot,T1\nR1,０.５\n", "'０.５' is not a number"),
    ("robot,T1\nR1,1_0\n", "'1_0' is not a number"),
    ("robot,T1\nR1,nan\n", "'nan' is not a number"),
    ("robot,T1\nR1,-inf\n", "'-inf' is not a number"),
    ("robot,T1\nR1,0.5²\n", "'0.5²' is not a number"),
    ("robot,T1\nR1," + "5" * 200_000 + "\n", "line 2: not valid CSV: field larger than"),
])
def test_csv_errors_are_clear(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        read_rates_csv(text)


def test_csv_reads_ascii_decimals() -> None:
    robots, tasks, rates = read_rates_csv("robot,T1,T2\nR1, .5 ,1e-1\nR2,+0.25,1\n")
    assert (robots, tasks, rates.tolist()) == (("R1", "R2"), ("T1", "T2"),
                                               [[0.5, 0.1], [0.25, 1.0]])
    assert float("١٢") == 12.0   # what the reader must not do


@pytest.mark.parametrize(("value", "shown"), [(math.nan, "nan"), (1.2, "1.2"), (-0.1, "-0.1"),
                                              (math.inf, "inf")])
def test_bad_rates_name_the_robot_and_task(value: float, shown: str) -> None:
    rates = np.full((2, 2), 0.5)
    rates[1, 0] = value
    with pytest.raises(ValueError, match=f"robot R2 for task T1 is {shown}"):
        AllocationProblem.build(["R1", "R2"], ["T1", "T2"], rates)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"robots": ["R1", "R1"]}, "duplicate robot id 'R1'"),
    ({"tasks": ["T1", "T1"]}, "duplicate task id 'T1'"),
    ({"rates": np.zeros((3, 2))}, r"shape \(3, 2\), expected \(robots, tasks\) = \(2, 2\)"),
    ({"teams": [0, 1]}, "at least one robot"),
    ({"teams": [["R9"], 1]}, "unknown robot 'R9'"),
    ({"teams": [1]}, "teams has 1 entries for 2 tasks"),
    ({"priorities": [-1, 0]}, "ranks"),
    ({"threshold": 1.0}, "threshold"),
])
def test_construction_errors_are_clear(kwargs: dict[str, object], message: str) -> None:
    args: dict[str, object] = {"robots": ["R1", "R2"], "tasks": ["T1", "T2"],
                               "rates": np.full((2, 2), 0.5)}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        AllocationProblem.build(**args)  # type: ignore[arg-type]


def test_rule_iii_is_strict_and_on_the_six_decimal_grid() -> None:
    p = AllocationProblem.build(["R1", "R2", "R3"], ["T1"], [[0.05], [0.0500004], [0.050001]])
    assert p.eligible[:, 0].tolist() == [False, False, True]


def test_eq_6_8_is_compared_on_decimals_not_binary_floats() -> None:
    # 0.15 + 0.15 and 0.1 + 0.2 differ as binary floats (the second is larger) but are equal
    # decimals: a tie, which the robot order breaks (R1 on T1), not the rounding of 0.1 + 0.2.
    p = AllocationProblem.build(["R1", "R2"], ["T1", "T2"], [[0.15, 0.1], [0.2, 0.15]])
    assert 0.1 + 0.2 > 0.15 + 0.15
    assert p.weight(0, 0) + p.weight(1, 1) == p.weight(0, 1) + p.weight(1, 0)
    assert exact.solve(p).assignments == {"T1": ("R1",), "T2": ("R2",)}


def _mission() -> Mission:
    robots = [Robot(id=f"R{i}", skills=("driving", "camera") if i <= 3 else ("driving", "arm"),
                    battery=3.3, position=(0.0, float(i)), failed=(i == 2)) for i in range(1, 5)]
    tasks = [Task(id="T1", skills=("driving", "camera"), target=(1.0, 1.0), priority="high"),
             Task(id="T7", robots="all:camera", skills=("driving", "camera"), target=(2.0, 2.0),
                  priority="low"),
             Task(id="T4", robots=2, skills=("driving", "arm"), target=(3.0, 3.0))]
    return Mission(robots=tuple(robots), tasks=tuple(tasks))


def test_from_mission_resolves_all_skill_over_working_robots() -> None:
    m = _mission()
    rates = np.full((4, 3), 0.6)
    p = AllocationProblem.from_mission(m, list(m.tasks), rates)
    assert p.fixed_team[1] == (0, 2)  # R1 and R3: R2 has a camera but failed
    assert p.team_size == (1, 2, 2)
    assert p.priority == (0, 2, 1)
    assert p.threshold == m.threshold
    assert not p.eligible[1].any()  # a failed robot takes nothing


def test_from_mission_respects_row_order_and_rejects_strangers() -> None:
    m = _mission()
    p = AllocationProblem.from_mission(m, [m.task("T7")], np.full((2, 1), 0.6), ["R3", "R1"])
    assert p.robots == ("R3", "R1")
    assert p.fixed_team[0] == (0, 1)
    with pytest.raises(ValueError, match="robot 'R9' is not in mission"):
        AllocationProblem.from_mission(m, [m.task("T7")], np.full((1, 1), 0.6), ["R9"])


def test_from_csv_text_rejects_unknown_task_names() -> None:
    with pytest.raises(ValueError, match="teams names task 'T9'"):
        AllocationProblem.from_csv_text(table_text("8_5"), {"T9": 2})


def test_check_names_the_broken_rule() -> None:
    p = AllocationProblem.build(["R1", "R2"], ["T1", "T2"], [[0.5, 0.01], [0.5, 0.5]],
                                teams=[1, 2])
    with pytest.raises(ValueError, match="Rule I: robot R1"):
        p.check({0: (0,), 1: (0, 1)})
    with pytest.raises(ValueError, match="Rule II: task T2 takes 2 robots, not 1"):
        p.check({1: (1,)})
    with pytest.raises(ValueError, match="Rule III: robot R1 may not take task T2"):
        p.check({1: (0, 1)})
