"""A robot's estimate of its own skill conditions from what it observes: P(K = Good | data).

The thesis's condition-detection agents judge a skill's condition; here they do it the way a
robot without a perfect self-test must, from evidence. Each skill's condition is Good or Bad
(the task network's K, M, O nodes), and the robot knows how each condition shows (its hardware's
datasheet, `SkillModel`) but not which one it is in. The estimate is the exact posterior of a
two-state hidden Markov model (evidence adds to the log-odds of Good):

- prior: P(K = Good | J = has it), the table set's K row (or the robot's `skill_condition`);
- a use that worked / failed: likelihood 1 - q or q, q the per-use failure probability of the
  condition (`world.conditions.use_failure`);
- driving x inches without stalling: exp(-s x), s the stall hazard per inch (`world.stall`);
- a look that spotted the target after t seconds: r exp(-r t); a look of t seconds that saw
  nothing: (1 - pi) + pi exp(-r t), r the detection rate (`world.detection_rate`), pi the prior
  that a target is there at all (`world.estimator.target_prior`);
- between observations a Good skill turns Bad at the degradation rate d per second
  (`world.fault_rates.skill_degradation`): P(Good) is multiplied by exp(-d dt).

With no observation the estimate is the prior exactly, so a robot that has not yet used a skill
bids as the nominal model does. On a long run the posterior concentrates on the true condition.

>>> est = ConditionEstimate({"camera": 0.9}, {"camera": SkillModel(fail_good=0.02,
...                                                                fail_bad=0.3)})
>>> est.p_good("camera")
0.9
>>> est.uses("camera", worked=0, failed=3)
>>> round(est.p_good("camera"), 4)
0.0027
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from bnmrta.core.domain import WorldSpec, skill_value
from bnmrta.core.tables import TableSet

#: Log-odds are kept within these bounds (P(Good) between about 2e-22 and 1 - 2e-22), so
#: that no finite amount of later evidence is ignored.
LOGIT_BOUND = 50.0


@dataclass(frozen=True)
class SkillModel:
    """How a skill's observations arise in each condition (the robot's datasheet)."""

    fail_good: float = 0.0       # P(a use fails | Good)
    fail_bad: float = 0.0        # P(a use fails | Bad)
    stall_good: float = 0.0      # stall hazard per inch driven | Good (driving)
    stall_bad: float = 0.0
    rate_good: float = 0.0       # detection rate per second looked | Good (camera)
    rate_bad: float = 0.0


def skill_models(spec: WorldSpec, skills: tuple[str, ...]) -> dict[str, SkillModel]:
    """Every skill's `SkillModel` from the world's configuration (docs/world.md)."""
    uf = spec.conditions.use_failure
    out = {}
    for s in skills:
        out[s] = SkillModel(
            fail_good=skill_value(uf.good, s, 0.02), fail_bad=skill_value(uf.bad, s, 0.3),
            stall_good=spec.stall.good if s == "driving" else 0.0,
            stall_bad=spec.stall.bad if s == "driving" else 0.0,
            rate_good=spec.detection_rate.good if s == "camera" else 0.0,
            rate_bad=spec.detection_rate.bad if s == "camera" else 0.0)
    return out


def prior_conditions(tables: TableSet, skills: tuple[str, ...],
                     declared: Mapping[str, float]) -> dict[str, float]:
    """P(K = Good | has the skill) for each skill: the robot's declared `skill_condition`,
    else the table set's K row."""
    return {s: float(declared.get(s, tables.k_for(s)[0, 0])) for s in skills}


def _logit(p: float) -> float:
    if p <= 0.0:
        return -LOGIT_BOUND
    if p >= 1.0:
        return LOGIT_BOUND
    return max(-LOGIT_BOUND, min(LOGIT_BOUND, math.log(p / (1.0 - p))))


def _log_ratio(a: float, b: float) -> float:
    """log(a / b) for likelihoods, with a zero likelihood as the bound."""
    if a <= 0.0 and b <= 0.0:
        return 0.0
    if a <= 0.0:
        return -2.0 * LOGIT_BOUND
    if b <= 0.0:
        return 2.0 * LOGIT_BOUND
    return math.log(a / b)


class ConditionEstimate:
    """The posterior P(Good) of each skill of one robot, updated observation by observation."""

    def __init__(self, priors: Mapping[str, float], models: Mapping[str, SkillModel], *,
                 degradation_rate: float = 0.0, target_prior: float = 0.5,
                 start: float = 0.0) -> None:
        self.priors = dict(priors)
        self.models = dict(models)
        self.degradation_rate = degradation_rate
        self.target_prior = target_prior
        self.p = dict(self.priors)
        self.t = start
        #: each skill's log-likelihood ratio of a use that worked and of one that failed
        self._use_lr = {s: (_log_ratio(1.0 - m.fail_good, 1.0 - m.fail_bad),
                            _log_ratio(m.fail_good, m.fail_bad))
                        for s, m in self.models.items()}

    # ------------------------------------------------------------------ the filter
    @property
    def skills(self) -> tuple[str, ...]:
        return tuple(self.p)

    def p_good(self, skill: str) -> float:
        return self.p[skill]

    def predict(self, now: float) -> None:
        """Let time pass: a Good skill may have turned Bad (P(Good) times exp(-d dt))."""
        dt = now - self.t
        self.t = max(self.t, now)
        if dt <= 0.0 or self.degradation_rate <= 0.0:
            return
        keep = math.exp(-self.degradation_rate * dt)
        for s in self.p:
            self.p[s] *= keep

    def _evidence(self, skill: str, log_lr: float) -> None:
        if skill not in self.p or log_lr == 0.0:
            return
        z = max(-LOGIT_BOUND, min(LOGIT_BOUND, _logit(self.p[skill]) + log_lr))
        self.p[skill] = 1.0 / (1.0 + math.exp(-z))

    def uses(self, skill: str, worked: int, failed: int) -> None:
        """Uses of the skill that worked and that failed."""
        lr = self._use_lr.get(skill)
        if lr is None:
            return
        self._evidence(skill, worked * lr[0] + failed * lr[1])

    def driven(self, inches: float) -> None:
        """The robot drove `inches` without its drive stalling (slow progress is none)."""
        m = self.models.get("driving")
        if m is not None and inches > 0.0:
            self._evidence("driving", -(m.stall_good - m.stall_bad) * inches)

    def look(self, seconds: float, found: bool) -> None:
        """A look with the camera: the target spotted after `seconds`, or nothing seen in
        `seconds` (maybe there was nothing to see)."""
        m = self.models.get("camera")
        if m is None or seconds < 0.0:
            return
        g, b = m.rate_good, m.rate_bad
        if found:
            lr = _log_ratio(g * math.exp(-g * seconds), b * math.exp(-b * seconds))
        else:
            pi = self.target_prior
            lr = _log_ratio(1.0 - pi + pi * math.exp(-g * seconds),
                            1.0 - pi + pi * math.exp(-b * seconds))
        self._evidence("camera", lr)

    # ------------------------------------------------------------------ persistence
    def to_json(self) -> dict[str, Any]:
        return {"p_good": dict(self.p), "t": self.t}

    def restore(self, data: Mapping[str, Any]) -> None:
        """Carry on from a saved state (a backup agent taking over)."""
        self.p.update({str(s): float(v) for s, v in data.get("p_good", {}).items()
                       if s in self.p})
        self.t = float(data.get("t", self.t))
