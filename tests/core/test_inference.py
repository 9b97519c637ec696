"""The success-rate query's independence claims, and `RateMemo` returning its very floats.

`RateMemo` rests on two claims about `success_rate_matrix`: a pair's rate depends on the robot
only through (A, B, battery bin, P(K=Good) of the task's skills) and on the cost only through
its bin, and a task's rate does not depend on the tasks (or robots) computed with it. Both are
checked here to the last bit, then the memo against a fresh computation over many random
states chosen so that states repeat (conditions and batteries drawn from a few values, costs
anywhere), so that hits are exercised as much as misses.
"""

from __future__ import annotations

import numpy as np
import pytest

from bnmrta.core.domain import Robot, RobotType, Task
from bnmrta.core.inference import RateMemo, robot_evidence, skill_conditions, success_rate_matrix
from bnmrta.core.tables import TableSet, expert_tables, thesis_as_run_tables
from tests.core._reference import SKILL_POOL, random_robot, random_tables, random_task

#: conditions and batteries from a few values, so that evidence repeats
CONDITIONS = (0.0, 0.35, 0.9, 1.0)
BATTERIES = (2.2, 2.99, 3.0, 3.5, 4.0, 4.7)


def _bits(a: np.ndarray) -> list[str]:
    return [float(x).hex() for x in np.asarray(a).ravel()]


def _table_sets(rng: np.random.Generator) -> list[TableSet]:
    return [expert_tables(), thesis_as_run_tables(),
            random_tables(rng, (1, 2, 3), [f"T{j}" for j in range(8)])]


def _repeating_robot(rng: np.random.Generator) -> Robot:
    skills = tuple(s for s in SKILL_POOL if rng.random() < 0.6)
    cond = {s: float(rng.choice(CONDITIONS)) for s in skills if rng.random() < 0.5}
    failed_skills = tuple(s for s in skills if rng.random() < 0.1)
    return Robot(id="R1", type=RobotType.MT if rng.random() < 0.3 else RobotType.ST,
                 other_tasks=int(rng.integers(0, 5)), skills=skills, skill_condition=cond,
                 battery=float(rng.choice(BATTERIES)), position=(0.0, 0.0),
                 failed=bool(rng.random() < 0.1), failed_skills=failed_skills)


def _costs(rng: np.random.Generator, n: int) -> np.ndarray:
    """Costs in every bin: 0, bin edges, inside bins, beyond the last, unreachable."""
    out = rng.uniform(0.0, 60.0, size=n)
    pick = rng.random(n)
    out[pick < 0.1] = np.inf
    out[(pick >= 0.1) & (pick < 0.2)] = 3.0 * rng.integers(0, 16, size=n)[
        (pick >= 0.1) & (pick < 0.2)]
    out[(pick >= 0.2) & (pick < 0.25)] = 0.0
    return out


def test_a_rate_does_not_depend_on_the_tasks_or_robots_computed_with_it() -> None:
    """300 random problems (up to 5 robots x 7 tasks, random, expert and thesis tables):
    each pair's rate computed alone equals its entry of the whole matrix, bit for bit."""
    rng = np.random.default_rng(11)
    for case in range(300):
        tables = _table_sets(rng)[case % 3]
        robots = [random_robot(rng, f"R{i}") for i in range(int(rng.integers(1, 6)))]
        tasks = [random_task(rng, f"T{j}", int(rng.integers(1, 4)))
                 for j in range(int(rng.integers(1, 8)))]
        travel = np.stack([_costs(rng, len(tasks)) for _ in robots])
        whole = success_rate_matrix(robots, tasks, tables, travel)
        for j in range(len(tasks)):
            col = success_rate_matrix(robots, [tasks[j]], tables, travel[:, [j]])
            assert _bits(col) == _bits(whole[:, j])
        i = int(rng.integers(0, len(robots)))
        keep = sorted(set(rng.integers(0, len(tasks), size=3).tolist()))
        part = success_rate_matrix([robots[i]], [tasks[j] for j in keep], tables,
                                   travel[i, keep][None, :])
        assert _bits(part) == _bits(whole[i, keep])


def test_a_rate_depends_on_the_cost_only_through_its_bin() -> None:
    """Every bin of 200 random pairs: costs at the bin's start, inside it and just below its
    end give the same floats (the memo computes one cost per bin)."""
    rng = np.random.default_rng(12)
    for case in range(200):
        tables = _table_sets(rng)[case % 3]
        robot, task = random_robot(rng, "R1"), random_task(rng, "T1", int(rng.integers(1, 4)))
        w = tables.cost_bin_width
        for b in range(tables.n_cost_bins):
            costs = np.array([[b * w, (b + rng.random()) * w, np.nextafter((b + 1) * w, 0.0)]])
            rates = success_rate_matrix([robot], [task] * 3, tables, costs)
            assert len(set(_bits(rates))) == 1


@pytest.mark.parametrize("which", [0, 1, 2], ids=["expert", "thesis-as-run", "random"])
def test_the_memo_returns_the_very_floats_a_fresh_computation_gives(which: int) -> None:
    """3000 bids of random repeating states per table set (each 1-7 tasks of 1-5 skills, 1-3
    with the random tables, some sharing tables): the memo's row equals
    `success_rate_matrix`'s bit for bit, and both hits and misses occur (the test would not
    show a wrong hit otherwise)."""
    rng = np.random.default_rng(13 + which)
    tables = _table_sets(rng)[which]
    pool = [random_task(rng, f"T{j}", int(rng.integers(1, 6 if which != 2 else 4)))
            for j in range(8)]
    memo = RateMemo(tables)
    for _ in range(3000):
        robot = _repeating_robot(rng)
        tasks = [pool[j] for j in rng.choice(len(pool), size=int(rng.integers(1, 8)),
                                             replace=False)]
        travel = _costs(rng, len(tasks))
        got = memo.row(robot, tasks, travel)
        fresh = success_rate_matrix([robot], tasks, tables, travel[None, :])[0]
        assert _bits(got) == _bits(fresh)
    assert memo.hits > 1000 and memo.misses > 200


def test_the_memo_refuses_what_the_query_refuses_and_keeps_a_negative_zeros_sign() -> None:
    tables = expert_tables()
    memo = RateMemo(tables)
    robot = Robot(id="R1", skills=("driving", "camera"), battery=3.3, position=(0, 0),
                  skill_condition={"camera": -0.0})
    task = Task(id="T1", skills=("driving", "camera"), target=(1, 1))
    fresh = success_rate_matrix([robot], [task], tables, np.array([[4.0]]))[0]
    assert _bits(memo.row(robot, [task], np.array([4.0]))) == _bits(fresh)
    assert memo.hits == memo.misses == 0          # computed afresh, not remembered
    with pytest.raises(ValueError, match="NaN"):
        memo.row(robot, [task], np.array([np.nan]))
    with pytest.raises(ValueError, match="shape"):
        memo.row(robot, [task], np.array([1.0, 2.0]))


def test_the_memo_stays_bounded() -> None:
    """A memo of 50 entries asked 400 times about three tasks, one with a new condition each
    time and two remembered: it keeps at most 50 entries and answers right when it clears."""
    rng = np.random.default_rng(14)
    tables = expert_tables()
    memo = RateMemo(tables, max_entries=50)
    tasks = [Task(id="T1", skills=("driving",), target=(0, 0)),
             Task(id="T2", skills=("camera",), target=(0, 0)),
             Task(id="T3", skills=("driving", "camera"), target=(0, 0))]
    travel = np.array([5.0, 7.0, 40.0])
    for _ in range(400):
        robot = Robot(id="R1", skills=("driving", "camera"), battery=3.3, position=(0, 0),
                      skill_condition={"driving": float(rng.random())})
        got = memo.row(robot, tasks, travel)
        assert _bits(got) == _bits(success_rate_matrix([robot], tasks, tables,
                                                       travel[None, :])[0])
        assert len(memo._rows) <= 50


def test_one_robots_skill_conditions_are_its_evidence_row() -> None:
    """3000 random robots (conditions, failures, skills had or lacked, repeated skills) and the
    three kinds of table set: `skill_conditions` is `robot_evidence`'s p_good row, bit for bit,
    in its order."""
    rng = np.random.default_rng(31)
    for tables in _table_sets(rng):
        for _ in range(1000):
            robot = _repeating_robot(rng)
            skills = [str(s) for s in rng.choice(SKILL_POOL, size=int(rng.integers(1, 6)))]
            ev = robot_evidence([robot], tables, skills)
            got = skill_conditions(robot, tables, skills)
            assert list(got) == list(ev.skills)
            assert [float(v).hex() for v in got.values()] == _bits(ev.p_good[0])
