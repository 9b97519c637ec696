"""The world's account of an attempt: the true conditions at its start, what acted, the cause."""

from __future__ import annotations

from typing import Any

from bnmrta.core.domain import Mission
from bnmrta.world.outcomes import attempt_accounts
from bnmrta.world.sim import World

from .conftest import Loop


def world(**conditions: Any) -> tuple[World, Loop]:
    m = Mission.model_validate({
        "robots": [{"id": "C", "skills": ["driving", "camera"], "battery": 4.5,
                    "position": [0, 0]},
                   {"id": "A", "skills": ["driving", "arm"], "battery": 4.5,
                    "position": [10, 0]}],
        "tasks": [{"id": "T1", "skills": ["driving", "camera"], "target": [0, 0]},
                  {"id": "T2", "skills": ["driving", "arm"], "target": [10, 0],
                   "deliver_to": [10, 10]}],
        "map": {"bounds": [[-20, -20], [20, 20]]},
        "world": {"model": "uncertain", "detect_time": 2.0,
                  "fault_rates": {"robot_failure": 0.0, "skill_degradation": 0.0},
                  "conditions": conditions}})
    lp = Loop()
    return World(m, lp, 0), lp


SKILLS = {"T1": ("driving", "camera"), "T2": ("driving", "arm")}


def test_a_failed_use_is_the_cause_and_the_conditions_are_those_at_the_start() -> None:
    w, lp = world(p_bad={"*": 0.0}, use_failure={"good": {"*": 0.0, "arm": 1.0}})
    w.hardware("A").move_target((10, 0), (10, 10), lambda ok: None, waypoints=[(10, 10)])
    lp.run(until=5.0)
    w.degrade_skill("A", "arm", 0.0)            # later: Bad, after the attempt
    attempt = {"robot": "A", "task": "T2", "started": 0.0, "ended": 1.0, "success": False}
    (acc,) = attempt_accounts(w.events, [attempt], SKILLS)
    assert acc["success"] is False and acc["cause"] == "use:arm"
    assert acc["conditions"] == {"driving": "good", "arm": "good"}
    assert acc["failed_uses"] == {"arm": 1}
    later = dict(attempt, started=6.0, ended=7.0)
    assert attempt_accounts(w.events, [later], SKILLS)[0]["conditions"]["arm"] == "bad"


def test_a_missed_target_fails_an_attempt_the_robot_thinks_it_completed() -> None:
    w, lp = world(p_bad={"*": 0.0}, use_failure={"good": {"*": 0.0}})
    looks: list[bool] = []
    for _ in range(20):
        w.hardware("C").detect_target((0, 0), looks.append)
        lp.run()
    assert True in looks and False in looks       # rate 1/s over 2 s: 86% spotted
    t_miss = next(e.t for e in w.events if e.kind == "target_not_found")
    attempts = [{"robot": "C", "task": "T1", "started": t_miss - 2.0, "ended": t_miss,
                 "success": True},
                {"robot": "C", "task": "T1", "started": 100.0, "ended": 101.0,
                 "success": True}]
    miss, quiet = attempt_accounts(w.events, attempts, SKILLS)
    assert (miss["success"], miss["cause"]) == (False, "missed detection")
    assert (quiet["success"], quiet["cause"]) == (True, None)


def test_a_robot_that_stalled_names_the_stall() -> None:
    w, lp = world(p_bad={"driving": 1.0}, use_failure={"bad": {"*": 0.0}})
    w.hardware("C").drive([(0, 19), (19, 19), (19, -19), (-19, -19), (-19, 19)] * 4,
                          lambda ok: None)
    lp.run(until=400.0)
    assert not w.alive("C")
    end = next(e.t for e in w.events if e.kind == "robot_failure")
    (acc,) = attempt_accounts(w.events, [{"robot": "C", "task": "T1", "started": 0.0,
                                          "ended": end, "success": False}], SKILLS)
    assert acc["cause"] == "stall" and acc["conditions"]["driving"] == "bad"
