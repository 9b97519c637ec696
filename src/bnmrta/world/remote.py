"""The hardware seam over the network: a robot's `Hardware` served by another process.

`HardwareServer` runs next to the world (the simulated one, `bnmrta world`) and
`RemoteHardware` in each robot process, where the execution agents use it exactly like a local
`Hardware`. Both speak only the `Runtime` protocol, so they work over any runtime; live, they
go over zenoh, signed like every team message. docs/hardware.md describes the protocol, which
is also what a real robot's driver would have to offer to replace the simulated world.

Protocol (topics; `R` is the robot id):

- `hw/cmd`, REQUEST from `R/hardware` to `world/hardware`: `{"call", "op", ...}` with `op` one
  of `drive` (`waypoints`), `stop`, `detect_target` (`point`), `move_target` (`src`, `dst`)
  and `scan`. `call` is unique per robot process run.
- `hw/done`, INFORM to `R/hardware`: `{"call", "ok", "state"}` once the action ended.
- `hw/state`, INFORM to `R/hardware`: `{"state"}` whenever the robot's state changed (checked
  every world tick), after every command, and when the robot's process (re)appears. A state is
  `{"pose", "battery", "alive", "carrying", "conditions", "scan"}`.

The synchronous getters of `Hardware` (pose, battery, alive, skill_condition, range_scan)
answer from the last state received, so an agent never blocks on the network. `range_scan`
returns the last scan and asks for a fresh one, so the world senses exactly as often as the
agents ask (its side effects, such as logging a sensed obstacle, happen as in simulation), one
round trip later. When the world's process disappears, every pending action ends with False.
"""

from __future__ import annotations

import itertools
import logging
import secrets
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from bnmrta.core.domain import Box, Point, Robot
from bnmrta.runtime.base import Message, Performative, Runtime, node_of
from bnmrta.topics import HW_CMD, HW_DONE, HW_STATE, WORLD_NODE
from bnmrta.topics import LIVELINESS as LIVELINESS_TOPIC
from bnmrta.world.sim import World

log = logging.getLogger("bnmrta.hardware")

CMD, DONE, STATE = HW_CMD, HW_DONE, HW_STATE
SERVER = f"{WORLD_NODE}/hardware"
OPS = ("drive", "stop", "detect_target", "move_target", "scan", "task_started")


def _box_json(b: Box) -> list[list[float]]:
    return [list(b.min), list(b.max)]


def _box(raw: Any) -> Box:
    return Box(min=(float(raw[0][0]), float(raw[0][1])), max=(float(raw[1][0]), float(raw[1][1])))


def _point(raw: Any) -> Point:
    return (float(raw[0]), float(raw[1]))


class RemoteHardware:
    """`Hardware` for robot `robot.id`, its body being served by `world_node`'s process."""

    def __init__(self, rt: Runtime, robot: Robot, world_node: str = WORLD_NODE) -> None:
        self.rt = rt
        self.robot_id = robot.id
        self.endpoint = f"{robot.id}/hardware"
        self.server = f"{world_node}/hardware"
        self.world_node = world_node
        self._run = secrets.token_hex(4)
        self._ids = itertools.count(1)
        self._pending: dict[str, Callable[[bool], None]] = {}
        self._state: dict[str, Any] = {
            "pose": [float(robot.position[0]), float(robot.position[1])],
            "battery": robot.battery, "alive": not robot.failed, "carrying": None,
            "conditions": {}, "diagnostics": {}, "scan": [],
        }
        self.states_received = 0
        rt.subscribe(self.endpoint, STATE, self._on_state)
        rt.subscribe(self.endpoint, DONE, self._on_done)
        rt.subscribe(self.endpoint, LIVELINESS_TOPIC, self._on_presence)

    # --- the Hardware protocol ---------------------------------------------------------------

    def pose(self) -> Point:
        return _point(self._state["pose"])

    def battery(self) -> float:
        return float(self._state["battery"])

    def alive(self) -> bool:
        return bool(self._state["alive"])

    def drive(self, waypoints: Sequence[Point], on_done: Callable[[bool], None]) -> None:
        self._call("drive", on_done, waypoints=[list(p) for p in waypoints])

    def stop(self) -> None:
        self._call("stop", None)

    def range_scan(self) -> list[Box]:
        self._call("scan", None)
        return [_box(b) for b in self._state["scan"]]

    def detect_target(self, point: Point, on_done: Callable[[bool], None]) -> None:
        self._call("detect_target", on_done, point=list(point))

    def move_target(self, src: Point, dst: Point, on_done: Callable[[bool], None]) -> None:
        self._call("move_target", on_done, src=list(src), dst=list(dst))

    def skill_condition(self, skill: str) -> float | None:
        c = self._state["conditions"].get(skill)
        return None if c is None else float(c)

    def task_started(self, task: str, evidence: Mapping[str, Any]) -> None:
        self._call("task_started", None, task=task, evidence=dict(evidence))

    def diagnostics(self) -> dict[str, Any]:
        """The body's device counters as last reported (`World.diagnostics`)."""
        return dict(self._state.get("diagnostics", {}))

    def carrying(self) -> str | None:
        c = self._state["carrying"]
        return None if c is None else str(c)

    # --- internals ---------------------------------------------------------------------------

    @property
    def pending(self) -> int:
        return len(self._pending)

    def _call(self, op: str, on_done: Callable[[bool], None] | None, **args: Any) -> None:
        call = f"{self._run}.{next(self._ids)}"
        if on_done is not None:
            self._pending[call] = on_done
        self.rt.publish(Message(Performative.REQUEST, self.endpoint, CMD,
                                {"call": call, "op": op, **args}, receiver=self.server))

    def _on_state(self, msg: Message) -> None:
        if node_of(msg.sender) == self.world_node:
            self._state.update(msg.content["state"])
            self.states_received += 1

    def _on_done(self, msg: Message) -> None:
        if node_of(msg.sender) != self.world_node:
            return
        if "state" in msg.content:
            self._state.update(msg.content["state"])
        cb = self._pending.pop(str(msg.content.get("call")), None)
        if cb is not None:  # unknown: a previous run's call, or a duplicate
            cb(bool(msg.content.get("ok")))

    def _on_presence(self, msg: Message) -> None:
        if msg.content["node"] == self.world_node and not msg.content["alive"]:
            calls, self._pending = self._pending, {}
            if calls:
                log.warning("%s: the world's process is gone; %d pending action(s) failed",
                            self.robot_id, len(calls))
            for cb in calls.values():
                cb(False)


class HardwareServer:
    """Serves every robot's `Hardware` of a `World` to robot processes (see module doc)."""

    def __init__(self, rt: Runtime, world: World, tick: float | None = None) -> None:
        self.rt = rt
        self.world = world
        self._sent: dict[str, dict[str, Any]] = {}
        self._scans: dict[str, list[list[list[float]]]] = {}
        self.commands = 0
        rt.subscribe(SERVER, CMD, self._on_cmd)
        rt.subscribe(SERVER, LIVELINESS_TOPIC, self._on_presence)
        self._tick = tick if tick is not None else world.spec.tick
        self._timer = rt.call_later(self._tick, self._poll)
        self._stopped = False

    def stop(self) -> None:
        self._stopped = True
        self._timer.cancel()
        self.rt.unsubscribe(SERVER)

    def state(self, rid: str) -> dict[str, Any]:
        """What robot `rid`'s sensors tell its agents now."""
        r = self.world.robots[rid]
        m = r.motion
        return {
            "pose": [r.position[0], r.position[1]],
            "battery": r.battery,
            "alive": r.alive,
            "carrying": m.carrying if m is not None else None,
            "conditions": {s: self.world.self_test(rid, s) for s in r.spec.skills},
            "diagnostics": self.world.diagnostics(rid),
            "scan": self._scans.get(rid, []),
        }

    def push(self, rid: str, force: bool = False) -> None:
        st = self.state(rid)
        if force or st != self._sent.get(rid):
            self._sent[rid] = st
            self.rt.publish(Message(Performative.INFORM, SERVER, STATE, {"state": st},
                                    receiver=f"{rid}/hardware"))

    def _poll(self) -> None:
        if self._stopped:
            return
        for rid in self.world.robots:
            self.push(rid)
        self._timer = self.rt.call_later(self._tick, self._poll)

    def _on_presence(self, msg: Message) -> None:
        node = str(msg.content["node"])
        if msg.content["alive"] and node in self.world.robots:
            self.push(node, force=True)

    def _on_cmd(self, msg: Message) -> None:
        rid = node_of(msg.sender)
        op = msg.content.get("op")
        call = str(msg.content.get("call", ""))
        if rid not in self.world.robots or op not in OPS:
            log.warning("hardware: ignored %r from %s", op, msg.sender)
            return
        self.commands += 1
        w = self.world

        def done(ok: bool) -> None:
            self._sent[rid] = st = self.state(rid)
            self.rt.publish(Message(Performative.INFORM, SERVER, DONE,
                                    {"call": call, "ok": ok, "state": st},
                                    receiver=f"{rid}/hardware"))

        c = msg.content
        try:
            if op == "drive":
                w.drive(rid, [_point(p) for p in c["waypoints"]], done)
            elif op == "stop":
                w.stop(rid)
            elif op == "detect_target":
                w.detect(rid, _point(c["point"]), done)
            elif op == "move_target":
                w.move_target(rid, _point(c["src"]), _point(c["dst"]), done)
            elif op == "task_started":
                w.task_started(rid, str(c["task"]), dict(c.get("evidence", {})))
            else:
                self._scans[rid] = [_box_json(b) for b in w.scan(rid)]
        except (KeyError, TypeError, ValueError, IndexError) as e:
            log.warning("hardware: bad %s from %s: %s", op, msg.sender, e)
            if op in ("drive", "detect_target", "move_target"):
                done(False)
            return
        self.push(rid)
