"""The execution agency (Sec. 7.4): hardware control and condition detection agents.

Each agent drives one device through the `Hardware` protocol and keeps what it measured in the
knowledge base; other agents ask it for work over the robot's local bus and hear back the same
way. Hardware callbacks that arrive after an agent died are dropped (a dead agent sends
nothing), which is what the planning agent's `drive/reset` handling is for.
"""

from __future__ import annotations

from typing import Any

from bnmrta.agents.estimation import ConditionEstimate, prior_conditions, skill_models
from bnmrta.agents.framework import AgencyKind, Agent
from bnmrta.core.domain import Box, Point
from bnmrta.runtime.base import Message
from bnmrta.world.hardware import Hardware

#: The KB meta key of a robot's condition estimate (kept so a backup agent carries on).
ESTIMATE_KEY = "condition/estimate"


def _hw(agent: Agent) -> Hardware:
    hw = agent.ctx.hardware
    if hw is None:
        raise RuntimeError(f"{agent.endpoint} needs hardware")
    return hw


def _points(raw: Any) -> list[Point]:
    return [(float(p[0]), float(p[1])) for p in raw]


class DriveAgent(Agent):
    """Drives the robot along waypoints and keeps its pose and battery in the KB."""

    name = "drive"
    agency = AgencyKind.EXECUTION
    thesis_names = ("run_linkbot",)
    crucial = True

    def setup(self) -> None:
        self.on_local("drive", self._drive)
        self.on_local("drive/stop", lambda m: self._stop())
        self.on_local("state", self._state)
        self.every(self.settings.pose_period, self.store_state)
        self._seq = 0
        self.local("drive/reset", {})   # a fresh drive agent: planners re-send their commands

    def store_state(self) -> None:
        hw = _hw(self)
        p = hw.pose()
        self.kb.update_robot(self.robot_id, position=p, battery=hw.battery())

    def _drive(self, msg: Message) -> None:
        hw = _hw(self)
        self._seq += 1
        goal = msg.content.get("goal", "")
        seq = self._seq
        reply = str(msg.content.get("reply", "planning"))

        def done(ok: bool) -> None:
            self.store_state()
            self.local("drive/done", {"ok": ok, "goal": goal, "seq": seq}, to=reply)
            self.local("drive/idle", {"ok": ok})
        hw.drive(_points(msg.content["waypoints"]), done)
        self.local("drive/started", {"goal": goal})

    def _stop(self) -> None:
        _hw(self).stop()

    def _state(self, msg: Message) -> None:
        """Store the state now, then pass the request's payload on (fresh pose for rates)."""
        self.store_state()
        self.local(str(msg.content["topic"]), dict(msg.content.get("payload", {})),
                   to=str(msg.content["to"]))


class ArmAgent(Agent):
    """Carries a target with the arm (the robots of Fig. 7.8)."""

    name = "arm"
    agency = AgencyKind.EXECUTION
    thesis_names = ("(arm control: added for the arm robots of Fig. 7.8)",)

    def setup(self) -> None:
        self.on_local("arm/move", self._move)

    def _move(self, msg: Message) -> None:
        hw = _hw(self)
        src = _points([msg.content["src"]])[0]
        dst = _points([msg.content["dst"]])[0]
        task = msg.content.get("task")

        def done(ok: bool) -> None:
            self.kb.update_robot(self.robot_id, position=hw.pose(), battery=hw.battery())
            self.kb.store_observation(self.now(), "arm", task, {"ok": ok})
            self.local("arm/done", {"ok": ok, "task": task}, to="planning")
            self.local("drive/idle", {"ok": ok})
        hw.move_target(src, dst, done)
        self.local("drive/started", {"goal": task})


class CameraAgent(Agent):
    """Takes the picture at a task's point and files it for target detection."""

    name = "camera"
    agency = AgencyKind.EXECUTION
    thesis_names = ("run_camera",)

    def setup(self) -> None:
        self.on_local("camera/detect", self._detect)

    def _detect(self, msg: Message) -> None:
        hw = _hw(self)
        point = _points([msg.content["point"]])[0]
        task = str(msg.content["task"])
        t0 = self.now()

        def done(seen: bool) -> None:
            # the "photo": what the camera pipeline reported at that point
            self.kb.store_observation(self.now(), "photo", task,
                                      {"point": list(point), "target_visible": seen})
            self.local("camera/photo", {"task": task}, to="target_detection")
            if self.settings.mission.world.estimating:   # how long it took is evidence
                self.local("condition/look", {"seconds": self.now() - t0, "found": seen},
                           to="condition")
        hw.detect_target(point, done)


class SensorAgent(Agent):
    """Scans with the IR range sensor while the robot moves; files what it sees."""

    name = "sensor"
    agency = AgencyKind.EXECUTION
    thesis_names = ("run_sensor",)

    def setup(self) -> None:
        self.moving = False
        self.on_local("drive/started", lambda m: self._set_moving(True))
        self.on_local("drive/idle", lambda m: self._set_moving(False))
        self.every(self.settings.sensor_period, self._scan)

    def _set_moving(self, moving: bool) -> None:
        self.moving = moving
        if moving:
            self._scan()

    def _scan(self) -> None:
        if not self.moving:     # (most firings: the timer runs while the robot stands)
            return
        hw = _hw(self)
        if not hw.alive():
            return
        boxes = hw.range_scan()
        if boxes:
            data = [[list(b.min), list(b.max)] for b in boxes]
            self.kb.store_observation(self.now(), "range", None, {"boxes": data})
            self.local("sensor/scan", {"boxes": data}, to="map_update")


class ConditionAgent(Agent):
    """Judges the robot's failure and its skills' conditions and files them in the KB.

    Failure is `Hardware.alive()`. Conditions come from the hardware's self-test where it has
    one (the nominal world's reports the truth, as the thesis's robots did) and, where the world
    gives robots none (`world.estimating`), from the robot's own observations: its device
    counters (uses and failed uses of each skill, inches driven without a stall,
    `Hardware.diagnostics`) and the camera's looks, through the posterior of
    `bnmrta.agents.estimation.ConditionEstimate`. An estimate is filed as the skill's
    P(K=Good|J), the evidence of the robot's bids, once it moved `estimator.report_step` away
    from what the KB holds (the prior until then).
    """

    name = "condition"
    agency = AgencyKind.EXECUTION
    thesis_names = ("driving_condition_detection",)
    crucial = True

    def setup(self) -> None:
        self.estimate: ConditionEstimate | None = None
        self._seen: dict[str, Any] = {}
        #: the device counters' snapshot the last check read (`World.diagnostics`)
        self._diag: dict[str, Any] | None = None
        self._report_step = self.settings.mission.world.estimator.report_step
        if self.settings.mission.world.estimating:
            self.estimate = self._estimator()
            self.on_local("condition/look", self._look)
        self.every(self.settings.condition_period, self.check, first=0.0)
        self.on_local("drive/idle", lambda m: self.check())

    def _estimator(self) -> ConditionEstimate:
        """A fresh estimate from the priors, or the one a previous instance saved in the KB."""
        spec = self.settings.mission.world
        robot = self.settings.mission.robot(self.robot_id)
        skills = tuple(s for s in robot.skills if s not in robot.failed_skills)
        est = ConditionEstimate(
            prior_conditions(self.settings.tables, skills, robot.skill_condition),
            skill_models(spec, skills), degradation_rate=spec.fault_rates.skill_degradation,
            target_prior=spec.estimator.target_prior, start=self.now())
        saved = self.kb.get_meta(ESTIMATE_KEY)
        if saved:
            est.restore(saved["estimate"])
            self._seen = dict(saved["seen"])
        return est

    def teardown(self) -> None:
        if self.estimate is not None:
            self._save()

    def _save(self) -> None:
        """Keep the estimate and the counters it has seen in the KB. Saved when an estimate is
        filed, after a look and on an orderly stop: a backup that starts from an older save
        re-reads the counters since, so only what happened after it is read again."""
        assert self.estimate is not None
        self.kb.set_meta(ESTIMATE_KEY, {"estimate": self.estimate.to_json(), "seen": self._seen})

    def _look(self, msg: Message) -> None:
        if self.estimate is None:
            return
        self.estimate.predict(self.now())
        self.estimate.look(float(msg.content["seconds"]), bool(msg.content["found"]))
        self._save()
        self.check()

    def _observe(self, hw: Hardware) -> None:
        """Feed the device counters that moved since the last check to the estimate."""
        est = self.estimate
        assert est is not None
        est.predict(self.now())
        probe = getattr(hw, "diagnostics", None)
        diag: dict[str, Any] = probe() if callable(probe) else {}
        if diag is self._diag:
            return      # the simulated world's snapshot, unchanged: no counter moved
        self._diag = diag
        uses, faults = diag.get("uses", {}), diag.get("faults", {})
        seen_uses, seen_faults = self._seen.get("uses", {}), self._seen.get("faults", {})
        odometer = float(diag.get("odometer", 0.0))
        if uses == seen_uses and faults == seen_faults and \
                odometer == float(self._seen.get("odometer", 0.0)):
            return      # no counter moved (most checks): nothing to feed the estimate
        moved = False
        if uses != seen_uses or faults != seen_faults:   # (while driving: the odometer only)
            for s in est.skills:
                du = int(uses.get(s, 0)) - int(seen_uses.get(s, 0))
                df = int(faults.get(s, 0)) - int(seen_faults.get(s, 0))
                if du > 0 or df > 0:
                    est.uses(s, worked=max(du - df, 0), failed=max(df, 0))
                    moved = True
        driven = odometer - float(self._seen.get("odometer", 0.0))
        if driven > 0.0:
            est.driven(driven)
            moved = True
        if moved:       # kept in memory: a fresh agent re-reads the counters since the save
            self._seen = {"uses": dict(uses), "faults": dict(faults), "odometer": odometer}

    def check(self) -> None:
        """File the robot's failure and conditions when they differ from what the KB holds.

        Most checks change nothing (every `condition_period`, mostly while no counter moved),
        so the new conditions are gathered as changes to the KB's row first and the row's
        copy is made only when there is one (the same dict, in the same key order)."""
        hw = _hw(self)
        rec = self.kb.robot_record(self.robot_id)
        failed = not hw.alive()
        probe = getattr(hw, "skill_condition", None)
        held = rec.conditions
        changes: dict[str, float] = {}
        est = self.estimate
        if est is not None and not failed:
            self._observe(hw)
            step, priors = self._report_step, est.priors
            for s, p in est.p.items():      # `_estimated`, against the row itself
                if abs(p - held.get(s, priors[s])) >= step:
                    changes[s] = p
        if callable(probe) and not failed:
            for s in rec.spec.skills:
                c = probe(s)
                if c is not None and (changes[s] if s in changes else held.get(s)) != float(c):
                    changes[s] = float(c)
        if failed == rec.failed and not changes:
            return
        conditions = dict(held)
        conditions.update(changes)
        if failed != rec.failed or conditions != held:
            if est is not None:
                self._save()
            self.kb.update_robot(self.robot_id, failed=failed, conditions=conditions)
            self.kb.store_observation(self.now(), "condition", None,
                                      {"failed": failed, "conditions": conditions})
            self.local("condition/changed", {"failed": failed, "conditions": conditions,
                                             "was_failed": rec.failed})


def boxes_from(raw: Any) -> list[Box]:
    return [Box(min=(float(b[0][0]), float(b[0][1])), max=(float(b[1][0]), float(b[1][1])))
            for b in raw]
