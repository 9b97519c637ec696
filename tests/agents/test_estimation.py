"""The condition estimator: its posterior, its calibration on the world's mechanism, its limit.

Statistical checks use n robots (stated) and 4 standard errors: a mean of posteriors p_i
against the share of robots whose condition is Good has the standard error
sqrt(sum p_i (1 - p_i)) / n when the posteriors are calibrated.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bnmrta.agents.estimation import (
    ConditionEstimate,
    SkillModel,
    prior_conditions,
    skill_models,
)
from bnmrta.core.domain import Mission, WorldSpec
from bnmrta.core.tables import expert_tables
from bnmrta.world.sim import World
from tests.world.conftest import Loop

CAMERA = SkillModel(fail_good=0.02, fail_bad=0.3, rate_good=1.0, rate_bad=0.2)
DRIVE = SkillModel(fail_good=0.02, fail_bad=0.3, stall_good=0.0002, stall_bad=0.005)


def odds(p: float) -> float:
    return p / (1.0 - p)


def test_without_observations_the_estimate_is_the_prior() -> None:
    est = ConditionEstimate({"camera": 0.9, "driving": 0.8}, {"camera": CAMERA,
                                                              "driving": DRIVE})
    est.predict(100.0)                     # no degradation rate: time alone changes nothing
    est.uses("camera", worked=0, failed=0)
    assert est.p_good("camera") == 0.9 and est.p_good("driving") == 0.8


def test_each_kind_of_evidence_multiplies_the_odds_by_its_likelihood_ratio() -> None:
    est = ConditionEstimate({"camera": 0.9, "driving": 0.8}, {"camera": CAMERA,
                                                              "driving": DRIVE},
                            target_prior=0.5)
    est.uses("camera", worked=4, failed=1)
    want = odds(0.9) * (0.98 / 0.7) ** 4 * (0.02 / 0.3)
    assert odds(est.p_good("camera")) == pytest.approx(want, rel=1e-12)
    est.look(1.5, found=True)              # spotted after 1.5 s: density ratio
    want *= (1.0 * math.exp(-1.5)) / (0.2 * math.exp(-0.2 * 1.5))
    assert odds(est.p_good("camera")) == pytest.approx(want, rel=1e-12)
    est.look(3.0, found=False)             # nothing in 3 s, maybe nothing there
    want *= (0.5 + 0.5 * math.exp(-3.0)) / (0.5 + 0.5 * math.exp(-0.6))
    assert odds(est.p_good("camera")) == pytest.approx(want, rel=1e-12)
    est.driven(100.0)                      # 100 in without a stall
    assert odds(est.p_good("driving")) == pytest.approx(
        odds(0.8) * math.exp(-(0.0002 - 0.005) * 100.0), rel=1e-12)


def test_degradation_between_observations_and_a_saved_state() -> None:
    est = ConditionEstimate({"arm": 0.9}, {"arm": CAMERA}, degradation_rate=0.01)
    est.predict(10.0)
    assert est.p_good("arm") == pytest.approx(0.9 * math.exp(-0.1))
    again = ConditionEstimate({"arm": 0.9}, {"arm": CAMERA}, degradation_rate=0.01)
    again.restore(est.to_json())
    assert again.p_good("arm") == est.p_good("arm") and again.t == 10.0


def test_models_and_priors_come_from_the_world_and_the_tables() -> None:
    spec = WorldSpec.model_validate({"model": "uncertain",
                                     "conditions": {"use_failure": {"bad": {"arm": 0.5}}},
                                     "stall": {"bad": 0.01}, "detection_rate": {"good": 2.0}})
    m = skill_models(spec, ("driving", "camera", "arm"))
    assert m["arm"].fail_bad == 0.5 and m["camera"].fail_bad == 0.3
    assert m["driving"].stall_bad == 0.01 and m["camera"].stall_bad == 0.0
    assert m["camera"].rate_good == 2.0 and m["arm"].rate_good == 0.0
    assert prior_conditions(expert_tables(), ("driving", "camera"), {"camera": 0.5}) == {
        "driving": 0.8, "camera": 0.5}


def fleet(n: int) -> Mission:
    return Mission.model_validate({
        "robots": [{"id": f"R{i}", "skills": ["driving", "sensor"], "battery": 4.5,
                    "position": [0.0, 0.0]} for i in range(n)],
        "tasks": [{"id": "T", "skills": ["driving"], "target": [1.0, 1.0]}],
        "world": {"model": "uncertain", "fault_rates": {"robot_failure": 0.0,
                                                        "skill_degradation": 0.0},
                  "conditions": {"p_bad": {"sensor": 0.1}}}})


def estimates_after(world: World, uses: int) -> tuple[list[float], list[bool]]:
    """Every robot scans `uses` times; its estimate from its counters, and its truth."""
    spec = world.mission.world
    p, good = [], []
    for rid in world.robots:
        for _ in range(uses):
            world.hardware(rid).range_scan()
        est = ConditionEstimate(prior_conditions(expert_tables(), ("sensor",), {}),
                                skill_models(spec, ("sensor",)))
        d = world.diagnostics(rid)
        est.uses("sensor", worked=d["uses"]["sensor"] - d["faults"].get("sensor", 0),
                 failed=d["faults"].get("sensor", 0))
        p.append(est.p_good("sensor"))
        good.append(world.condition_of(rid, "sensor") == 1.0)
    return p, good


def test_the_estimate_is_calibrated_on_the_worlds_own_mechanism() -> None:
    """The world draws Bad with 0.1, the table's prior is P(Good) = 0.9: after 5 uses each,
    among robots whose estimate is above (below) 1/2, the share of Good sensors is the mean
    estimate there. n = 4000 robots."""
    n = 4000
    p, good = estimates_after(World(fleet(n), Loop(), 1), uses=5)
    pa, ga = np.array(p), np.array(good)
    for sel in (pa >= 0.5, pa < 0.5):
        k = int(sel.sum())
        assert k > 100
        se = math.sqrt(float((pa[sel] * (1 - pa[sel])).sum())) / k
        assert abs(ga[sel].mean() - pa[sel].mean()) <= 4 * se + 1e-12


def test_the_estimate_converges_to_the_truth_on_a_long_run() -> None:
    """After 400 uses a robot is sure of its sensor's condition: P(Good) above 0.999 when
    Good, below 0.001 when Bad (n = 200 robots, about 20 of them Bad)."""
    p, good = estimates_after(World(fleet(200), Loop(), 2), uses=400)
    assert 5 <= good.count(False) <= 40
    assert all(q > 0.999 if g else q < 0.001 for q, g in zip(p, good, strict=True))



def test_uses_add_the_log_likelihood_ratio_of_each_use_to_the_bit() -> None:
    """2000 random updates (failure probabilities 0 and 1 included, so the bounds are met):
    the posterior after `uses` is, to the last bit, the logit of the prior plus worked times
    log((1 - q_good) / (1 - q_bad)) plus failed times log(q_good / q_bad), bounded, through
    the logistic."""
    rng = np.random.default_rng(3)
    for _ in range(2000):
        fg, fb = (float(rng.choice([0.0, 1.0])) if rng.random() < 0.1 else
                  float(rng.uniform(0.0, 0.6)) for _ in range(2))
        prior = float(rng.uniform(0.01, 0.99))
        worked, failed = int(rng.integers(0, 4)), int(rng.integers(0, 3))
        est = ConditionEstimate({"arm": prior}, {"arm": SkillModel(fail_good=fg, fail_bad=fb)})
        est.uses("arm", worked=worked, failed=failed)

        def log_ratio(a: float, b: float) -> float:
            if a <= 0.0 and b <= 0.0:
                return 0.0
            return -100.0 if a <= 0.0 else 100.0 if b <= 0.0 else math.log(a / b)
        lr = worked * log_ratio(1.0 - fg, 1.0 - fb) + failed * log_ratio(fg, fb)
        want = prior if lr == 0.0 else 1.0 / (1.0 + math.exp(
            -max(-50.0, min(50.0, math.log(prior / (1.0 - prior)) + lr))))
        assert est.p_good("arm") == want
