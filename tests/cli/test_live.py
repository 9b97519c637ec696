"""`bnmrta launch --report` and `bnmrta world --report`: the report staged beside its folder and
moved into place when complete, like `bnmrta run`'s, with a real team of processes on loopback
(mission time 4x the wall clock)."""

from __future__ import annotations

import io
import json
import os
import signal
import time
import warnings
from pathlib import Path

import pytest
from rich.console import Console

from bnmrta.cli.live import launch_command
from bnmrta.cli.run import run_command
from bnmrta.io.mission_file import load_mission
from bnmrta.learning.store import read_records
from bnmrta.mission.team import free_loopback_port, spawn
from bnmrta.runtime.wire import KEY_ENV, generate_team_key
from tests.cli.test_run import snapshot
from tests.conftest import MISSIONS, WALL_CLOCK

CH8 = MISSIONS / "ch8_centralized.yaml"
SPEED = 4.0
pytestmark = [pytest.mark.timeout(150), WALL_CLOCK]


def earlier_report(rep: Path) -> dict[str, bytes]:
    """A simulated run's report in `rep`; its files."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert run_command(CH8, rep, 0, console=Console(file=io.StringIO())) == 0
    return snapshot(rep)


def attempts(rep: Path) -> int:
    """How many attempts the report's timeline shows ended with an outcome, each a record: a
    robot's part done (`robot_done`) or failed (`task_failed`). (Not every `task_started`: an
    attempt abandoned, say re-allocated away when a loaded machine made a reply late, or still
    under way when the mission ended, has no outcome and no record.)"""
    kinds = [e["kind"] for e in json.loads((rep / "timeline.json").read_text())]
    return kinds.count("robot_done") + kinds.count("task_failed")


def test_launch_overwrite_leaves_exactly_the_new_run(tmp_path: Path) -> None:
    rep = tmp_path / "rep"
    before = earlier_report(rep)
    assert launch_command(CH8, rep, speed=SPEED, timeout=60.0, overwrite=True) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]   # nothing staged is left
    after = snapshot(rep)
    assert "live.json" not in before and json.loads(after["live.json"])["success"]
    assert {"summary.md", "records.sqlite", "kb/R1.sqlite", "logs/R1.log"} <= after.keys()
    # one run: the fleet's records are this run's attempts, not both runs'
    assert len(read_records(rep / "records.sqlite")) == attempts(rep) > 0
    assert after["summary.md"] != before["summary.md"]


class LiveTeam:
    """`bnmrta world --report REP` (staging its own report) and the mission's robots."""

    def __init__(self, tmp_path: Path, rep: Path, run: int) -> None:
        mission = load_mission(CH8)
        endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
        env = {**{k: v for k, v in os.environ.items() if k != KEY_ENV},
               KEY_ENV: generate_team_key()}
        self.logs = tmp_path / "logs" / str(run)
        self.world = spawn(["world", "--mission", str(CH8), "--listen", endpoint, "--report",
                            str(rep), "--overwrite", "--speed", str(SPEED), "--timeout", "60"],
                           env, self.logs / "world.log")
        self.robots = [spawn(["robot", "--mission", str(CH8), "--id", r.id, "--connect",
                              endpoint, "--kb", str(tmp_path / f"kbs{run}" / f"{r.id}.sqlite"),
                              "--speed", str(SPEED)], env, self.logs / f"{r.id}.log")
                       for r in mission.robots]

    def world_log(self) -> str:
        path = self.logs / "world.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def close(self) -> None:
        for p in [self.world, *self.robots]:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=10)


def test_world_report_is_moved_into_place_only_when_complete(tmp_path: Path) -> None:
    rep = tmp_path / "rep"
    before = earlier_report(rep)
    # 1. the world killed mid-mission: the earlier report is left byte for byte
    team = LiveTeam(tmp_path, rep, 1)
    try:
        deadline = time.monotonic() + 90
        while "starts (robots" not in team.world_log():
            assert team.world.poll() is None and time.monotonic() < deadline, team.world_log()
            time.sleep(0.05)
        time.sleep(1.0)   # mission time 4 s into the run
        team.world.send_signal(signal.SIGKILL)
        team.world.wait(timeout=10)
    finally:
        team.close()
    assert snapshot(rep) == before
    # 2. a run to the end: the folder holds the old report, then (in one rename) the new one
    names = set(os.listdir(rep))
    team = LiveTeam(tmp_path, rep, 2)
    try:
        deadline = time.monotonic() + 120
        while team.world.poll() is None:
            assert set(os.listdir(rep)) in (names, names | {"live.json"})
            assert time.monotonic() < deadline
            time.sleep(0.1)
        assert team.world.returncode == 0, team.world_log()[-3000:]
    finally:
        team.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kbs1", "kbs2", "logs", "rep"]
    after = snapshot(rep)
    assert json.loads(after["live.json"])["success"]
    assert {"live.json", "summary.md", "records.sqlite", "timeline.json"} <= after.keys()
    assert after.keys() - {"live.json"} <= before.keys()   # the knowledge bases of who worked
    assert len(read_records(rep / "records.sqlite")) == attempts(rep) > 0
