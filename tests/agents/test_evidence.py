"""An attempt's record: what the robot knew (its bid's conditions and rate) and J as "has it"."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from bnmrta.agents.evidence import given_c, p_success
from bnmrta.core.domain import Mission
from bnmrta.core.inference import RateMemo, success_rate_matrix
from bnmrta.core.tables import expert_tables, thesis_as_run_tables
from bnmrta.mission import run_mission
from bnmrta.mission.records import attempts_to_records
from tests.core._reference import random_robot, random_tables, random_task
from tests.mission.conftest import mission


def test_p_success_is_the_rate_given_that_the_robot_took_the_task() -> None:
    """P(C=Yes, H=Yes | ev) = P(C=Yes | ev) P(H=Yes | C=Yes, ev): the bid over P(C=Yes | ev),
    which for a lone robot at a given cost is P(C=Yes|A,B) P(D|C=Yes) / sum_C (...)."""
    ts = expert_tables()
    m = mission("ch8_distributed")
    robot, task = m.robots[2], m.tasks[0]
    bid = float(success_rate_matrix([robot], [task], ts, np.array([[7.0]]))[0, 0])
    c = ts.c[robot.a_state, 0]
    d = ts.d[:, 2]                                  # 7 s is the third 3-s bin
    p_c = c[0] * d[0] / (c[0] * d[0] + c[1] * d[1])
    assert p_success(robot, task, ts, 7.0) == pytest.approx(bid / p_c, rel=1e-12)
    assert given_c(ts) is given_c(ts)               # one copy per table set
    assert p_success(robot, task, ts, float("inf")) == 0.0


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_record_holds_the_bid_its_conditions_and_the_rate_awarded() -> None:
    r = run_mission(mission("ch8_distributed"))
    assert r.attempts
    for a in r.attempts:
        ev = a["evidence"]
        proc = next(p for p in r.processes if p.process == ev["process"])
        assert ev["rate"] == proc.rate(a["robot"], a["task"])
        task = r.mission.task(a["task"])
        assert set(ev["conditions"]) == set(task.skills) == set(ev["skills"])
        assert all(ev["skills"].values())
        assert 0.0 < ev["rate"] <= ev["p_success"] <= 1.0


def lone_robot(**robot: Any) -> Mission:
    return Mission.model_validate({
        "threshold": 0.0, "cpts": "expert",
        "robots": [{"id": "R1", "skills": ["driving", "camera"], "battery": 4.5,
                    "position": [0, 0], **robot}],
        "tasks": [{"id": "T1", "skills": ["driving", "camera"], "target": [6, 0]}],
        "world": {"time_limit": 60}})


def test_a_failed_skill_is_one_the_robot_has_in_bad_condition() -> None:
    """A robot whose camera failed bids with Table 6.9's condition (0.001) for it; its record
    says it has the camera (J = Yes), and so does the training record."""
    r = run_mission(lone_robot(failed_skills=["camera"]))
    (a,) = r.attempts
    assert a["evidence"]["skills"] == {"driving": True, "camera": True}
    assert a["evidence"]["conditions"]["camera"] == pytest.approx(0.001)
    assert a["evidence"]["conditions"]["driving"] == pytest.approx(0.8)
    (rec,) = attempts_to_records(r)["R1"]
    assert rec.skills == {"driving": True, "camera": True}


@pytest.mark.parametrize("which", [0, 1, 2], ids=["expert", "thesis-as-run", "random"])
def test_a_remembered_p_success_is_the_computed_one_bit_for_bit(which: int) -> None:
    """2000 random robots, tasks and costs per table set (conditions and batteries from a few
    values so that states repeat; costs in every bin, 0, unreachable): `p_success` with a
    `RateMemo` of `given_c(tables)` gives the very float it computes without one, and the
    memo both hits and misses (a wrong hit would show)."""
    rng = np.random.default_rng(40 + which)
    tables = [expert_tables(), thesis_as_run_tables(),
              random_tables(rng, (1, 2, 3), [f"T{j}" for j in range(6)])][which]
    pool = [random_task(rng, f"T{j}", int(rng.integers(1, 4))) for j in range(6)]
    memo = RateMemo(given_c(tables))
    for _ in range(2000):
        robot = random_robot(rng, "R1")
        robot = robot.model_copy(update={
            "battery": float(rng.choice([2.2, 3.0, 3.5, 4.7])),
            "skill_condition": {s: float(rng.choice([0.0, 0.35, 0.9]))
                                for s in robot.skills if rng.random() < 0.5}})
        task = pool[int(rng.integers(0, len(pool)))]
        cost = float(rng.choice([0.0, 3.0, float(rng.uniform(0, 60)), math.inf]))
        got = p_success(robot, task, tables, cost, memo)
        assert got.hex() == p_success(robot, task, tables, cost).hex()
    assert memo.hits > 500 and memo.misses > 100
