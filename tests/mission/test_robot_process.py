"""`bnmrta robot` as a real process before its mission starts (issue 13, item 11): it obeys
SIGTERM and SIGINT, and `--timeout` / `--start-timeout`, while waiting for a world that never
comes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bnmrta.runtime.wire import KEY_ENV
from tests.conftest import WALL_CLOCK
from tests.runtime.conftest import TEAM_KEY

from .conftest import MISSIONS

pytestmark = [pytest.mark.timeout(60), WALL_CLOCK]
WAITING = "waiting for the world to start the mission"


def robot(tmp_path: Path, *extra: str) -> subprocess.Popen[str]:
    env = {k: v for k, v in os.environ.items() if k != KEY_ENV} | {KEY_ENV: TEAM_KEY}
    return subprocess.Popen(
        [sys.executable, "-m", "bnmrta", "robot", "--mission",
         str(MISSIONS / "ch8_distributed.yaml"), "--id", "R1",
         "--kb", str(tmp_path / "R1.sqlite"), *extra],
        env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        text=True, start_new_session=True)


def wait_for(proc: subprocess.Popen[str], text: str, timeout: float) -> list[str]:
    """stderr lines until one contains `text` (the process still running)."""
    assert proc.stderr is not None
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"no line with {text!r}: {lines[-10:]}")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_robot_waiting_for_its_start_exits_on_a_signal(tmp_path: Path,
                                                         sig: signal.Signals) -> None:
    proc = robot(tmp_path)
    try:
        wait_for(proc, WAITING, 30.0)
        t0 = time.monotonic()
        os.killpg(proc.pid, sig)
        code = proc.wait(timeout=10.0)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert code == 1
    assert elapsed < 5.0        # the wait polls every 0.2 s; closing takes up to 3 s
    assert (tmp_path / "R1.sqlite").exists()          # its knowledge base is kept


@pytest.mark.parametrize("option", ["--timeout", "--start-timeout"])
def test_a_robot_whose_world_never_comes_exits_by_itself(tmp_path: Path, option: str) -> None:
    proc = robot(tmp_path, option, "2")
    try:
        wait_for(proc, WAITING, 30.0)
        t0 = time.monotonic()
        code = proc.wait(timeout=15.0)
        elapsed = time.monotonic() - t0
        assert proc.stderr is not None
        rest = proc.stderr.read()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert code == 1
    assert elapsed < 2.0 + 5.0
    assert "no mission start within 2 s" in rest


def test_a_robots_events_of_one_loop_turn_go_in_one_frame(tmp_path: Path) -> None:
    """A real robot process's node on a real zenoh session, and a second session standing in
    for the world's monitor: the events one handler emits reach the monitor in one message,
    in the order they happened; more than `EVENTS_PER_FRAME` go in several; a frame the
    robot sends after an event goes after it (the monitor checks what robots do in the order
    their events arrive); every event is counted."""
    from bnmrta.io.mission_file import load_mission
    from bnmrta.mission.protocol import MONITOR, mission_key
    from bnmrta.mission.robot_process import EVENTS_PER_FRAME, RobotProcess
    from bnmrta.runtime.base import Message, Performative
    from bnmrta.runtime.live import LiveRuntime, TransportConfig
    from bnmrta.topics import EVENTS, WORLD_NODE
    from tests.runtime.conftest import free_port

    mission = load_mission(MISSIONS / "ch8_distributed.yaml")
    key, port = TEAM_KEY.encode(), free_port()
    world = LiveRuntime(mission_key(mission), WORLD_NODE, key,
                        transport=TransportConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    rt = LiveRuntime(mission_key(mission), "R1", key,
                     transport=TransportConfig(connect=[f"tcp/127.0.0.1:{port}"]))
    got: list[Message] = []
    arrived: list[str] = []             # the world's receipts, events and a probe, in order
    world.subscribe(MONITOR, EVENTS, lambda m: (got.append(m), arrived.append("events")))
    world.subscribe(f"{WORLD_NODE}/probe", "probe", lambda m: arrived.append("probe"))
    proc = RobotProcess(mission, "R1", rt, tmp_path / "R1.sqlite")
    try:
        world.start()
        rt.start()
        deadline = time.monotonic() + 20
        while rt.alive_nodes() != {"R1", WORLD_NODE} and time.monotonic() < deadline:
            time.sleep(0.02)

        def turn(n: int) -> None:
            for k in range(n):
                proc._emit("probe", {"t": float(k), "k": k})
        rt.run_sync(lambda: turn(3))
        rt.run_sync(lambda: turn(EVENTS_PER_FRAME + 5))

        def then_a_message() -> None:
            # an event, then a frame to the team in the same turn: the event goes first
            proc._emit("probe", {"t": 9.0, "k": -1})
            rt.publish(Message(Performative.INFORM, "R1/x", "probe", {},
                               receiver=f"{WORLD_NODE}/probe"))
        rt.run_sync(then_a_message)
        deadline = time.monotonic() + 10
        while len(arrived) < 5 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        rt.close()
        world.close()
        proc.close()
    assert [len(m.content["events"]) for m in got] == [3, EVENTS_PER_FRAME, 5, 1]
    ks = [e["k"] for m in got for e in m.content["events"]]
    assert ks == [0, 1, 2, *range(EVENTS_PER_FRAME + 5), -1]
    assert all(e["kind"] == "probe" for m in got for e in m.content["events"])
    assert arrived == ["events"] * 4 + ["probe"]
    assert proc.events_sent == 3 + EVENTS_PER_FRAME + 5 + 1
