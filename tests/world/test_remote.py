"""The hardware seam over messages: `RemoteHardware` against `HardwareServer` on the simulated
runtime (deterministic, no processes), then the commands' input checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bnmrta.cli.live import robot_command
from bnmrta.core.domain import Mission
from bnmrta.errors import InputError
from bnmrta.mission.protocol import MissionClock, mission_key, plain
from bnmrta.runtime.live import LiveRuntime
from bnmrta.runtime.sim import SimRuntime
from bnmrta.runtime.wire import liveliness_message
from bnmrta.world.hardware import Hardware
from bnmrta.world.remote import HardwareServer, RemoteHardware
from bnmrta.world.sim import World
from tests.conftest import WALL_CLOCK

pytestmark = [pytest.mark.timeout(60), WALL_CLOCK]
ROOT = Path(__file__).resolve().parents[2]


def mission() -> Mission:
    return Mission.model_validate({
        "name": "remote hw/test",
        "robots": [
            {"id": "C", "skills": ["driving", "camera", "sensor"], "battery": 3.3,
             "position": [0, 0], "speed": 2.0, "sensor_range": 4.0},
            {"id": "A", "skills": ["driving", "arm"], "battery": 3.2, "position": [5, 0],
             "speed": 2.0},
        ],
        "tasks": [{"id": "T1", "skills": ["driving", "camera"], "target": [10, 0]}],
        "map": {"bounds": [[-20, -20], [20, 20]],
                "obstacles": [{"min": [2, 2], "max": [3, 3], "known": False}]},
        "world": {"tick": 0.25, "detect_time": 3.0, "detect_probability": 1.0},
    })


def setup() -> tuple[SimRuntime, World, HardwareServer, RemoteHardware, RemoteHardware]:
    m = mission()
    rt = SimRuntime()
    world = World(m, rt, np.random.default_rng(0))
    server = HardwareServer(rt, world)
    return rt, world, server, RemoteHardware(rt, m.robot("C")), RemoteHardware(rt, m.robot("A"))


def test_remote_hardware_is_a_hardware() -> None:
    *_, c, _a = setup()
    assert isinstance(c, Hardware)
    assert c.pose() == (0.0, 0.0) and c.battery() == 3.3 and c.alive()


def test_drive_completes_and_state_follows() -> None:
    rt, world, server, c, a = setup()
    done: list[tuple[float, bool]] = []
    c.drive([(4.0, 0.0)], lambda ok: done.append((rt.now(), ok)))
    rt.run(until=10.0)
    assert len(done) == 1 and done[0][1] is True
    assert done[0][0] == pytest.approx(2.0, abs=0.1)  # 4 inches at 2 in/s, plus latencies
    assert c.pose() == world.robots["C"].position == (4.0, 0.0)
    assert c.battery() == pytest.approx(world.robots["C"].battery)
    assert a.pose() == (5.0, 0.0)  # the other robot's state is its own
    assert server.commands == 1 and c.pending == 0


def test_stop_preempt_detect_and_carry() -> None:
    rt, world, _, c, a = setup()
    got: dict[str, list[bool]] = {"first": [], "second": [], "seen": [], "moved": []}
    c.drive([(10.0, 0.0)], got["first"].append)
    rt.run(until=1.0)
    c.drive([(-10.0, 0.0)], got["second"].append)  # preempts the first
    rt.run(until=2.0)
    c.stop()
    rt.run(until=3.0)
    assert got["first"] == [False] and got["second"] == [False]
    c.drive([(10.0, 0.0)], lambda ok: c.detect_target((10.0, 0.0), got["seen"].append))
    rt.run(until=20.0)
    assert got["seen"] == [True]
    a.drive([(10.0, 0.0)], lambda ok: a.move_target((10.0, 0.0), (10.0, 5.0),
                                                    got["moved"].append))
    rt.run(until=40.0)
    assert got["moved"] == [True]
    assert world.target_positions()["T1"] == (10.0, 5.0)


def test_range_scan_returns_the_last_scan_and_asks_for_a_new_one() -> None:
    rt, world, _, c, _a = setup()
    c.drive([(2.0, 0.0)], lambda ok: None)
    rt.run(until=5.0)
    assert c.range_scan() == []  # nothing scanned yet: the request goes out now
    rt.run(until=5.5)
    boxes = c.range_scan()
    assert len(boxes) == 1 and boxes[0].min[0] >= 2.0  # the unknown obstacle, sensed
    assert any(e.kind == "obstacle_sensed" for e in world.events)


def test_conditions_and_failure_reach_the_robot() -> None:
    rt, world, _, c, _a = setup()
    world.degrade_skill("C", "camera", 0.3)
    rt.run(until=1.0)
    assert c.skill_condition("camera") == 0.3
    assert c.skill_condition("driving") is None
    world.fail_robot("C")
    rt.run(until=2.0)
    assert not c.alive() and c.skill_condition("driving") == pytest.approx(0.001)


def test_the_worlds_disappearance_fails_pending_actions_and_old_calls_are_ignored() -> None:
    rt, _, server, c, _a = setup()
    done: list[bool] = []
    c.drive([(10.0, 0.0)], done.append)
    rt.run(until=1.0)
    server.stop()  # the world's process died: nobody answers any more
    rt.publish(liveliness_message("world", False, rt.now()))  # as the live runtime says it
    rt.run(until=2.0)
    assert done == [False] and c.pending == 0
    # a completion for a call this run never made (a previous run's) changes nothing
    from bnmrta.runtime.base import Message, Performative

    rt.publish(Message(Performative.INFORM, "world/hardware", "hw/done",
                       {"call": "old.1", "ok": True}, receiver="C/hardware"))
    rt.run(until=3.0)
    assert done == [False]


def test_commands_from_unknown_robots_or_ops_are_ignored(caplog: pytest.LogCaptureFixture) -> None:
    from bnmrta.runtime.base import Message, Performative

    rt, world, server, _c, _a = setup()
    rt.publish(Message(Performative.REQUEST, "X/hardware", "hw/cmd",
                       {"call": "1", "op": "drive", "waypoints": [[1, 1]]},
                       receiver="world/hardware"))
    rt.publish(Message(Performative.REQUEST, "C/hardware", "hw/cmd",
                       {"call": "2", "op": "self_destruct"}, receiver="world/hardware"))
    rt.run(until=1.0)
    assert server.commands == 0 and world.robots["C"].position == (0.0, 0.0)
    assert sum("ignored" in r.getMessage() for r in caplog.records) == 2


def test_mission_clock_holds_at_zero_until_the_epoch() -> None:
    import time

    rt = LiveRuntime("mc", "world", b"k" * 32)
    rt.set_clock(time.time() + 5.0)  # the world sets the epoch just ahead at the start
    clock = MissionClock(rt)
    assert rt.now() < -4.0 and clock.now() == 0.0
    timer = clock.call_later(1.0, lambda: None)
    assert isinstance(timer.due, float)  # type: ignore[attr-defined]
    assert timer.due == pytest.approx(1.0, abs=0.05)  # type: ignore[attr-defined]


def test_helpers() -> None:
    assert mission_key(mission()) == "remote_hw_test"
    assert plain({"a": np.float64(0.5), "b": (1, np.int64(2)), 3: np.arange(2)}) == {
        "a": 0.5, "b": [1, 2], "3": [0, 1]}


def test_robot_command_input_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = ROOT / "missions" / "ch8_centralized.yaml"
    monkeypatch.setenv("BNMRTA_TEAM_KEY", "k" * 32)
    with pytest.raises(InputError, match="no robot 'R9'"):
        robot_command(path, "R9")
    with pytest.raises(InputError, match="no such mission file"):
        robot_command(tmp_path / "missing.yaml", "R1")
    monkeypatch.delenv("BNMRTA_TEAM_KEY")
    with pytest.raises(InputError, match="no team key"):
        robot_command(path, "R1")
    # a knowledge base of another mission is refused rather than overwritten
    from bnmrta.kb import KnowledgeBase

    kb_path = tmp_path / "R1.sqlite"
    with KnowledgeBase(kb_path, "R1") as kb:
        kb.set_meta("mission", "another mission")
    monkeypatch.setenv("BNMRTA_TEAM_KEY", "k" * 32)
    with pytest.raises(InputError, match="another mission"):
        robot_command(path, "R1", kb=kb_path, start_timeout=0.1, timeout=0.1)
    # a client needs a router to connect to; a mode zenoh does not have is refused
    with pytest.raises(InputError, match="--mode: client needs --connect"):
        robot_command(path, "R1", mode="client")
    with pytest.raises(InputError, match="--mode: 'router': use peer or client"):
        robot_command(path, "R1", mode="router")
    from bnmrta.mission.team import start_team

    with pytest.raises(InputError, match="--topology: 'star': use mesh or router"):
        start_team(path, tmp_path / "rep", topology="star")
    assert not (tmp_path / "rep").exists()  # refused before anything was written or started



def remote_in(model: dict[str, object]) -> tuple[SimRuntime, World, RemoteHardware]:
    doc = mission().model_dump(mode="json")
    doc["world"].update(model)
    m = Mission.model_validate(doc)
    rt = SimRuntime()
    world = World(m, rt, 0)
    HardwareServer(rt, world)
    return rt, world, RemoteHardware(rt, m.robot("C"))


def test_the_uncertain_world_sends_counters_and_no_self_test() -> None:
    rt, world, c = remote_in({"model": "uncertain",
                              "conditions": {"p_bad": {"*": 1.0},
                                             "use_failure": {"bad": {"sensor": 1.0}}}})
    for _ in range(3):
        c.range_scan()
    c.drive([(3.0, 0.0)], lambda ok: None)
    rt.run(until=5.0)
    d = c.diagnostics()
    assert d["uses"]["sensor"] == 3 and d["faults"]["sensor"] == 3
    assert d == world.diagnostics("C") and d["odometer"] > 0.0
    assert world.condition_of("C", "camera") == 0.0
    assert c.skill_condition("camera") is None and c.skill_condition("driving") is None


def test_a_robot_declares_its_task_to_the_truth_world_over_the_network() -> None:
    rt, world, c = remote_in({"model": "truth", "truth_cpts": "expert"})
    c.task_started("T1", {"d": 5.0, "e": 3.3})
    rt.run(until=1.0)
    (draw,) = [e for e in world.events if e.kind == "truth_outcome"]
    assert draw.robot == "C" and draw.data["task"] == "T1"
