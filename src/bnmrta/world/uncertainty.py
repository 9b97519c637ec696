"""The uncertain world's hidden mechanisms (`world: {model: uncertain}`, docs/world.md).

Outcomes emerge from state the robots cannot see, driven by the factors the task networks model,
but never by the networks themselves (drawing outcomes from the tables that predict them would
make the predictions calibrated by construction and a calibration study meaningless):

- **conditions**: each skill of each robot is Good or Bad, drawn once per mission (Bad with
  `conditions.p_bad`; a robot's `skill_condition` in the mission file is its P(Good) instead; a
  `failed_skills` entry is Bad and never works), and changed by degradation faults;
- **uses**: each use of a skill (a drive command, a look, a carry, a range scan) fails with
  `conditions.use_failure` of its condition;
- **stalls**: driving stalls for good after an exponential amount of hazard, `stall` per inch
  driven in the driving condition (P(no stall over L inches) = exp(-rate * L));
- **looking**: a present target is spotted after an exponential time of rate `detection_rate`
  of the camera's condition (P(spotted within t) = 1 - exp(-rate * t));
- **brown-outs**: below `battery.brownout_voltage` a robot fails at a rate per second growing
  linearly to `battery.brownout_rate` at `battery.min_voltage`.

Every draw comes from its own named stream (`bnmrta.world.streams`): the k-th use of R1's camera
gets the same number whatever the other robots do. Hazards are exponential clocks: one Exp(1)
threshold per robot, spent as the hazard accumulates, so where a robot stalls or browns out
depends on how it drives and works, while the draw itself does not. This class only keeps the
hidden state and answers questions about it; `bnmrta.world.sim.World` acts on the answers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bnmrta.core.domain import Mission, WorldSpec, skill_value
from bnmrta.world.streams import Streams

#: What `conditions.p_bad`, `use_failure` and `battery.use_drain` fall back to for a skill that
#: their maps name neither by name nor by ``*``.
FALLBACK_P_BAD = 0.1
FALLBACK_USE_FAILURE = {"good": 0.02, "bad": 0.3}
DRIVING, CAMERA = "driving", "camera"
#: how many numbers of a use stream `Uncertainty.use` draws at once
USE_DRAWS = 64


@dataclass
class HazardClock:
    """An exponential clock: the event happens once the hazard spent reaches `threshold`."""

    threshold: float
    spent: float = 0.0

    def spend(self, hazard: float) -> bool:
        """Add hazard; True when the event has happened (to rounding: a step cut to end where
        the clock runs out does end it)."""
        self.spent += hazard
        return self.spent >= self.threshold * (1.0 - 1e-12)

    def left(self) -> float:
        return max(self.threshold - self.spent, 0.0)


@dataclass
class _Brownout:
    clock: HazardClock
    rate: float = 0.0        # per second, at the voltage of `since`
    since: float = 0.0       # mission time the rate holds from


class Uncertainty:
    """The hidden conditions and hazard clocks of every robot of one mission."""

    def __init__(self, mission: Mission, streams: Streams) -> None:
        self.spec: WorldSpec = mission.world
        self.streams = streams
        self.good: dict[tuple[str, str], bool] = {}
        self.broken: set[tuple[str, str]] = set()
        self._stall: dict[str, HazardClock] = {}
        self._brownout: dict[str, _Brownout] = {}
        #: each use stream's next draws, the next one last (`use`)
        self._ahead: dict[tuple[str, str], list[float]] = {}
        #: P(a use fails) by (skill, Good?) and volts a use takes by skill, looked up once in
        #: the spec (every use asks)
        self._use_failure: dict[tuple[str, bool], float] = {}
        self._use_drain: dict[str, float] = {}
        p_bad = self.spec.conditions.p_bad
        for r in mission.robots:
            for s in r.skills:
                p_good = r.skill_condition.get(s, 1.0 - skill_value(p_bad, s, FALLBACK_P_BAD))
                u = float(streams.get("condition", r.id, s).random())
                self.good[(r.id, s)] = u < p_good and s not in r.failed_skills
                if s in r.failed_skills:
                    self.broken.add((r.id, s))
            self._stall[r.id] = HazardClock(float(streams.get("stall", r.id).exponential()))
            self._brownout[r.id] = _Brownout(
                HazardClock(float(streams.get("brownout", r.id).exponential())))

    # ------------------------------------------------------------------ conditions
    def is_good(self, robot: str, skill: str) -> bool:
        return self.good.get((robot, skill), False)

    def degrade(self, robot: str, skill: str, p_good: float) -> bool:
        """A degradation fault: the skill is Good afterwards with probability `p_good` (0 for
        the random faults: Bad). Returns the new condition."""
        u = float(self.streams.get("degrade", robot, skill).random())
        good = u < p_good and (robot, skill) not in self.broken
        self.good[(robot, skill)] = good
        return good

    def use_failure(self, robot: str, skill: str) -> float:
        """P(one use of the skill fails) in its present condition."""
        if (robot, skill) in self.broken:
            return 1.0
        good = self.is_good(robot, skill)
        p = self._use_failure.get((skill, good))
        if p is None:
            uf = self.spec.conditions.use_failure
            p = self._use_failure[(skill, good)] = (
                skill_value(uf.good, skill, FALLBACK_USE_FAILURE["good"]) if good
                else skill_value(uf.bad, skill, FALLBACK_USE_FAILURE["bad"]))
        return p

    def use(self, robot: str, skill: str) -> bool:
        """One use of the skill: True when it works (one draw of its own stream).

        The stream's numbers are drawn `USE_DRAWS` at a time: the same doubles, in the same
        order, as one draw a use (a generator fills an array with the draws it would give one
        by one), and nothing else draws from a use stream."""
        key = (robot, skill)
        ahead = self._ahead.get(key)
        if not ahead:
            ahead = self._ahead[key] = self.streams.get("use", robot, skill).random(
                USE_DRAWS).tolist()[::-1]
        return ahead.pop() >= self.use_failure(robot, skill)

    def use_drain(self, skill: str) -> float:
        """Volts one use of the skill takes."""
        v = self._use_drain.get(skill)
        if v is None:
            v = self._use_drain[skill] = skill_value(self.spec.battery.use_drain, skill, 0.0)
        return v

    # ------------------------------------------------------------------ stalls
    def stall_rate(self, robot: str) -> float:
        """The stall hazard per inch driven, in the robot's driving condition."""
        st = self.spec.stall
        return st.good if self.is_good(robot, DRIVING) else st.bad

    def inches_to_stall(self, robot: str) -> float:
        """How far the robot drives before it stalls, if its condition stays as it is."""
        rate = self.stall_rate(robot)
        return math.inf if rate <= 0.0 else self._stall[robot].left() / rate

    def drove(self, robot: str, inches: float) -> bool:
        """The robot drove `inches`; True when its drive has stalled."""
        return self._stall[robot].spend(self.stall_rate(robot) * inches)

    # ------------------------------------------------------------------ looking
    def look_time(self, robot: str) -> float:
        """Seconds of looking until the camera would spot a present target (one draw: an
        Exp(1) variate over the rate of the camera's condition)."""
        e = float(self.streams.get("look", robot).exponential())
        dr = self.spec.detection_rate
        rate = dr.good if self.is_good(robot, CAMERA) else dr.bad
        return math.inf if rate <= 0.0 else e / rate

    # ------------------------------------------------------------------ brown-outs
    def brownout_rate(self, volts: float) -> float:
        """The brown-out hazard per second at a voltage (0 above `brownout_voltage`)."""
        b = self.spec.battery
        if volts >= b.brownout_voltage:
            return 0.0
        if volts <= b.min_voltage or b.brownout_voltage == b.min_voltage:
            return b.brownout_rate
        return b.brownout_rate * (b.brownout_voltage - volts) / (b.brownout_voltage
                                                                 - b.min_voltage)

    def voltage_changed(self, robot: str, volts: float, now: float) -> float:
        """The robot's voltage is `volts` from `now` on: spend the hazard of the voltage it had
        since the last change, and return the seconds until it browns out if the voltage stays
        (0: now; inf: never)."""
        bo = self._brownout[robot]
        happened = bo.clock.spend(bo.rate * max(now - bo.since, 0.0))
        bo.rate, bo.since = self.brownout_rate(volts), now
        if happened:
            return 0.0
        return math.inf if bo.rate <= 0.0 else bo.clock.left() / bo.rate
