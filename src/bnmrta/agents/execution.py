"""The execution agency (Sec. 7.4): hardware control and condition detection agents.

Each agent drives one device through the `Hardware` protocol and keeps what it measured in the
knowledge base; other agents ask it for work over the robot's local bus and hear back the same
way. Hardware callbacks that arrive after an agent died are dropped (a dead agent sends
nothing), which is what the planning agent's `drive/reset` handling is for.
"""

from __future__ import annotations

from typing import Any

from bnmrta.agents.framework import AgencyKind, Agent
from bnmrta.core.domain import Box, Point
from bnmrta.runtime.base import Message
from bnmrta.world.hardware import Hardware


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

        def done(seen: bool) -> None:
            # the "photo": what the camera pipeline reported at that point
            self.kb.store_observation(self.now(), "photo", task,
                                      {"point": list(point), "target_visible": seen})
            self.local("camera/photo", {"task": task}, to="target_detection")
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
        hw = _hw(self)
        if not self.moving or not hw.alive():
            return
        boxes = hw.range_scan()
        if boxes:
            data = [[list(b.min), list(b.max)] for b in boxes]
            self.kb.store_observation(self.now(), "range", None, {"boxes": data})
            self.local("sensor/scan", {"boxes": data}, to="map_update")


class ConditionAgent(Agent):
    """Checks the robot's driving (and other skills' self-tests) and files the result."""

    name = "condition"
    agency = AgencyKind.EXECUTION
    thesis_names = ("driving_condition_detection",)
    crucial = True

    def setup(self) -> None:
        self.every(self.settings.condition_period, self.check, first=0.0)
        self.on_local("drive/idle", lambda m: self.check())

    def check(self) -> None:
        hw = _hw(self)
        rec = self.kb.robot_record(self.robot_id)
        failed = not hw.alive()
        probe = getattr(hw, "skill_condition", None)
        conditions = dict(rec.conditions)
        if callable(probe) and not failed:
            for s in rec.spec.skills:
                c = probe(s)
                if c is not None and conditions.get(s) != float(c):
                    conditions[s] = float(c)
        if failed != rec.failed or conditions != rec.conditions:
            self.kb.update_robot(self.robot_id, failed=failed, conditions=conditions)
            self.kb.store_observation(self.now(), "condition", None,
                                      {"failed": failed, "conditions": conditions})
            self.local("condition/changed", {"failed": failed, "conditions": conditions,
                                             "was_failed": rec.failed})


def boxes_from(raw: Any) -> list[Box]:
    return [Box(min=(float(b[0][0]), float(b[0][1])), max=(float(b[1][0]), float(b[1][1])))
            for b in raw]
