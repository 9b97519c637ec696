"""The truth world: outcomes drawn from a table set used as the generative model.

Proportions over n draws must lie within 4 standard errors, 4 * sqrt(p (1 - p) / n), of the
network's own value; the network's value comes from the inference engine
(`bnmrta.core.inference` through `agents.evidence.p_success`), an independent computation of
what the world draws with `bnmrta.world.truth.draw_outcome`.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from bnmrta.agents.evidence import p_success
from bnmrta.core.domain import Mission
from bnmrta.core.tables import expert_tables
from bnmrta.errors import InputError
from bnmrta.world.sim import World

from .conftest import Loop

K = 4.0


def within(observed: float, p: float, n: int) -> bool:
    return abs(observed - p) <= K * math.sqrt(p * (1.0 - p) / n)


def fleet(n: int, **world: Any) -> Mission:
    """n robots at x = 0, 4 in apart; each one's task T<i> is 20 in east of it."""
    return Mission.model_validate({
        "robots": [{"id": f"R{i}", "skills": ["driving", "camera"], "battery": 4.5,
                    "position": [0.0, 4.0 * i]} for i in range(n)],
        "tasks": [{"id": f"T{i}", "skills": ["driving", "camera"], "target": [20.0, 4.0 * i]}
                  for i in range(n)],
        "map": {"bounds": [[-5, -5], [30, 4.0 * n + 5]]},
        "world": {"model": "truth", "truth_cpts": "expert", **world}})


def test_conditions_are_drawn_from_the_k_table() -> None:
    n = 3000
    w = World(fleet(n), Loop(), 5)
    for skill, p in (("driving", 0.8), ("camera", 0.9)):
        good = sum(w.condition_of(f"R{i}", skill) == 1.0 for i in range(n)) / n
        assert within(good, p, n)
    assert all(w.hardware(f"R{i}").skill_condition("camera") is None for i in range(5))


@pytest.mark.parametrize("cost,volts", [(5.0, 4.5), (25.0, 2.5)])
def test_outcomes_come_at_the_networks_own_success_rate(cost: float, volts: float) -> None:
    """Over robots whose conditions the mission drew from P(K | J), the share of H = Yes is
    P(H=Yes | C=Yes, D, E, J) as the inference engine computes it."""
    n = 3000
    m = fleet(n)
    w = World(m, Loop(), 7)
    for i in range(n):
        w.hardware(f"R{i}").task_started(f"T{i}", {"d": cost, "e": volts})
    draws = [e for e in w.events if e.kind == "truth_outcome"]
    assert len(draws) == n
    robot = m.robots[0].model_copy(update={"battery": volts})
    want = p_success(robot, m.tasks[0], expert_tables(), cost)
    assert within(sum(e.data["h"] for e in draws) / n, want, n)


def test_a_drawn_failure_happens_on_the_way_or_on_arrival() -> None:
    n = 400
    m = fleet(n)
    lp = Loop()
    w = World(m, lp, 3)
    done: dict[str, list[bool]] = {}
    for i, r in enumerate(m.robots):
        w.hardware(r.id).task_started(f"T{i}", {"d": 10.0, "e": 4.5})
        done[r.id] = []
        w.hardware(r.id).drive([(20.0, r.position[1])], done[r.id].append)
    lp.run()
    draws = {e.robot: e.data for e in w.events if e.kind == "truth_outcome"}
    causes = {d["cause"] for d in draws.values()}
    assert {None, "travel", "skill"} <= causes
    for rid, d in draws.items():
        r = w.robots[str(rid)]
        if d["h"]:
            assert r.alive and done[str(rid)] == [True] and r.position[0] == 20.0
            continue
        assert not r.alive and done[str(rid)] == [False]
        failure = next(e for e in w.events if e.kind == "robot_failure" and e.robot == rid)
        assert failure.data["reason"] == f"truth:{d['cause']}"
        if d["cause"] == "travel":
            assert r.odometer < 20.0
        else:                                  # it got there, and failed at the task
            assert r.odometer == pytest.approx(20.0)


def test_the_truth_tables_must_exist_and_be_normalised() -> None:
    with pytest.raises(InputError, match=r"world.truth_cpts"):
        World(fleet(1, truth_cpts="no-such-tables"), Loop(), 0)
    with pytest.warns(UserWarning), pytest.raises(InputError, match="normalised"):
        World(fleet(1, truth_cpts="thesis-as-run"), Loop(), 0)
