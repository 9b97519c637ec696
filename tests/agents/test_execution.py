"""The execution agents in whole missions: the condition agent's estimates and their takeover.

A long run: two robots drive eight tasks round a 60 x 60 map in the uncertain world (no
stalls, no random faults). Their drives are Good, their range sensors Bad with probability 1/2;
the tasks need only driving, so a robot that learns its sensor is Bad still works. A sensor is
used every half second while its robot moves, hundreds of times, which leaves each robot sure
of its sensor's condition.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import pytest

from bnmrta.agents.estimation import ConditionEstimate, prior_conditions, skill_models
from bnmrta.agents.execution import ESTIMATE_KEY, ConditionAgent
from bnmrta.core.domain import Mission
from bnmrta.core.tables import expert_tables
from bnmrta.kb import KnowledgeBase
from bnmrta.mission import run_mission
from bnmrta.mission.result import MissionResult


def ring(faults: list[dict[str, Any]] | None = None, **world: Any) -> Mission:
    """Two robots and eight tasks at the corners of a 60 x 60 map, two at a time."""
    pts = [(-25, -25), (25, -25), (25, 25), (-25, 25)] * 2
    tasks = [{"id": f"T{i}", "skills": ["driving"], "target": list(p),
              "release": "start" if i < 2 else f"completed:T{i - 2}"}
             for i, p in enumerate(pts)]
    return Mission.model_validate({
        "robots": [{"id": "A", "skills": ["driving", "sensor"], "battery": 4.5,
                    "position": [0, -5]},
                   {"id": "B", "skills": ["driving", "sensor"], "battery": 4.5,
                    "position": [0, 5]}],
        "tasks": tasks, "cpts": "expert", "faults": faults or [],
        "map": {"bounds": [[-30, -30], [30, 30]]},
        "world": {"model": "uncertain",
                  "fault_rates": {"robot_failure": 0.0, "skill_degradation": 0.0},
                  "stall": {"good": 0.0, "bad": 0.0},
                  "conditions": {"p_bad": {"driving": 0.0, "sensor": 0.5}}, **world}})


def hidden(r: MissionResult) -> dict[str, dict[str, str]]:
    return {e["robot"]: e["conditions"] for e in r.events if e["kind"] == "hidden_conditions"}


def saved(kb_dir: Path, rid: str) -> tuple[dict[str, float], dict[str, Any]]:
    with KnowledgeBase(kb_dir / f"{rid}.sqlite", rid) as kb:
        return kb.robot_record(rid).conditions, kb.get_meta(ESTIMATE_KEY)


@pytest.mark.parametrize("seed", [1, 2])
def test_robots_learn_their_sensors_condition_and_bid_with_it(tmp_path: Path,
                                                              seed: int) -> None:
    r = run_mission(ring(), seed=seed, kb_dir=tmp_path)
    assert r.success, r.verdict
    truth = hidden(r)
    for rid in ("A", "B"):
        conditions, state = saved(tmp_path, rid)
        uses = state["seen"]["uses"]["sensor"]
        assert uses > 150
        want_good = truth[rid]["sensor"] == "good"
        p = state["estimate"]["p_good"]["sensor"]
        assert p > 0.999 if want_good else p < 0.001
        # what the bids use: the KB's value, within the reporting step of the estimate
        assert conditions["sensor"] == pytest.approx(p, abs=ring().world.estimator.report_step)
        # the bids of its later attempts carried its driving estimate, not the table's 0.8
        later = [a for a in r.attempts if a["robot"] == rid][-1]
        assert later["evidence"]["conditions"]["driving"] > 0.8
        assert later["world"]["conditions"] == {"driving": "good"}


def test_a_condition_agent_that_takes_over_carries_on_from_the_saved_estimate(
        tmp_path: Path) -> None:
    """The condition agent crashes at 20 s; its backup starts a fresh one, which carries on
    from the KB: at the end the estimate holds every use and inch exactly once (it equals a
    fresh estimate given the final counters in one go)."""
    m = ring()
    r = run_mission(m, seed=1, kb_dir=tmp_path, kills=[(20.0, "A", "condition")])
    assert any(e["kind"] == "agent_killed" for e in r.events)
    conditions, state = saved(tmp_path, "A")
    seen = state["seen"]
    est = ConditionEstimate(prior_conditions(expert_tables(), ("driving", "sensor"), {}),
                            skill_models(m.world, ("driving", "sensor")))
    for s in ("driving", "sensor"):
        failed = seen["faults"].get(s, 0)
        est.uses(s, worked=seen["uses"][s] - failed, failed=failed)
    for s in ("driving", "sensor"):
        assert state["estimate"]["p_good"][s] == pytest.approx(est.p_good(s), rel=1e-9,
                                                               abs=1e-12)
        # and the KB holds it to within the reporting step
        assert conditions.get(s, 0.9 if s == "sensor" else 0.8) == pytest.approx(
            est.p_good(s), abs=m.world.estimator.report_step)
    # ... and it did carry on: its counters reach the end of the robot's true path (the
    # trajectory's samples, one a tick, cut the corners a tick passes: at most 1% here)
    path = [(x, y) for _, rid, x, y in r.trajectory if rid == "A"]
    length = sum(math.dist(p, q) for p, q in itertools.pairwise(path))
    assert length > 100.0 and length <= seen["odometer"] <= 1.01 * length


def test_the_nominal_world_keeps_the_self_test_and_estimates_nothing(tmp_path: Path) -> None:
    m = ring(model="nominal")
    r = run_mission(m, seed=1, kb_dir=tmp_path)
    assert r.success
    for rid in ("A", "B"):
        conditions, state = saved(tmp_path, rid)
        assert state is None and conditions == {}
    assert all(a["evidence"]["conditions"] == {"driving": 0.8} for a in r.attempts)


def _plain_check(self: ConditionAgent) -> None:
    """`ConditionAgent.check` computed plainly: the KB's row copied, updated and compared on
    every check (what the agent's own check, gathering changes first, must do to the bit)."""
    hw = self.ctx.hardware
    assert hw is not None
    rec = self.kb.robot_record(self.robot_id)
    failed = not hw.alive()
    probe = getattr(hw, "skill_condition", None)
    conditions = dict(rec.conditions)
    est = self.estimate
    if est is not None and not failed:
        self._observe(hw)
        conditions.update({s: p for s, p in est.p.items()
                           if abs(p - conditions.get(s, est.priors[s])) >= self._report_step})
    if callable(probe) and not failed:
        for s in rec.spec.skills:
            c = probe(s)
            if c is not None and conditions.get(s) != float(c):
                conditions[s] = float(c)
    if failed != rec.failed or conditions != rec.conditions:
        if est is not None:
            self._save()
        self.kb.update_robot(self.robot_id, failed=failed, conditions=conditions)
        self.kb.store_observation(self.now(), "condition", None,
                                  {"failed": failed, "conditions": conditions})
        self.local("condition/changed", {"failed": failed, "conditions": conditions,
                                         "was_failed": rec.failed})


def _conditions_filed(kb_dir: Path) -> dict[str, list[Any]]:
    out = {}
    for rid in ("A", "B"):
        with KnowledgeBase(kb_dir / f"{rid}.sqlite", rid) as kb:
            out[rid] = [(t, d) for t, _, _, d in kb.observations("condition")]
    return out


@pytest.mark.parametrize("model", ["uncertain", "nominal"])
def test_the_condition_check_files_what_the_plain_check_files(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, model: str) -> None:
    """A degraded sensor, then a failed robot: estimates (uncertain world) or self-tests
    (nominal) move, and the robot's failure is filed; the check gathering changes first files
    the same rows at the same times, and the runs are the same, as the plain check's."""
    faults = [{"at": 8.0, "kind": "skill_degradation", "robot": "B", "skill": "sensor",
               "condition": 0.0},
              {"at": 12.0, "kind": "skill_degradation", "robot": "A", "skill": "driving",
               "condition": 0.5},
              {"at": 30.0, "kind": "robot_failure", "robot": "A"}]
    m = ring(faults, model=model)
    fast = run_mission(m, seed=3, kb_dir=tmp_path / "fast")
    monkeypatch.setattr(ConditionAgent, "check", _plain_check)
    plain = run_mission(m, seed=3, kb_dir=tmp_path / "plain")
    filed = _conditions_filed(tmp_path / "fast")
    assert filed == _conditions_filed(tmp_path / "plain")
    assert len(filed["A"]) >= 2 and filed["A"][-1][1]["failed"] is True
    def done(r: MissionResult) -> list[Any]:      # (a solver's wall-clock seconds apart)
        return [{k: v for k, v in e.items() if k != "seconds"} for e in r.events]
    assert (done(fast), fast.attempts, fast.trajectory) == (
        done(plain), plain.attempts, plain.trajectory)
