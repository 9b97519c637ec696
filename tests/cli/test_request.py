"""`bnmrta request`: bad requests refused in one line before anything is sent; the exit code
from the robots' acknowledgements; and a real live team (zenoh, one process per robot) that
takes a task added with the command and completes it."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from rich.console import Console
from typer.testing import CliRunner

from bnmrta.cli import app
from bnmrta.cli.request import read_request, report
from bnmrta.core.domain import AddTask, CancelTask, RobotOut, Task
from bnmrta.errors import InputError
from bnmrta.mission.operator import Delivery
from bnmrta.mission.requests import Ack
from bnmrta.mission.team import Team, start_team
from tests.conftest import WALL_CLOCK
from tests.mission.conftest import MISSIONS
from tests.mission.test_live_team import wait_line

CH8 = MISSIONS / "ch8_distributed.yaml"
pytestmark = WALL_CLOCK


@pytest.mark.parametrize("body,line", [
    ('{"op": "set_priority", "task": "T1", "priority": "urgent"}',
     "error: request: priority: Input should be 'high', 'medium' or 'low'"),
    ('{"op": "robot_out", "robot": "R9"}',
     "error: request: robot: no robot 'R9' in mission 'ch8-distributed'"),
    ('{"op": "add_task", "task": {"id": "T3", "skills": ["driving"], "target": [1, 1]}}',
     "error: request: task.id: task 'T3' exists already"),
    ('{"op": "add_task", "task": {"id": "T9", "skills": ["driving"], "target": [99, 1]}}',
     "error: request: task.target: [99.0, 1.0] is outside the map bounds"),
    ('{"op": "cancel_task", "task": "T1"', "error: request: line 1: invalid JSON"),
])
def test_a_bad_request_is_one_line_and_exit_2_before_anything_is_sent(
        body: str, line: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("BNMRTA_TEAM_KEY", raising=False)   # never got as far as the key
    res = CliRunner().invoke(app, ["request", "--mission", str(CH8), body])
    assert res.exit_code == 2, res.output
    assert res.output.startswith(line) and res.output.count("\n") == 1, res.output


def test_a_request_file_is_yaml_or_json_and_its_errors_name_the_file(tmp_path: Path) -> None:
    f = tmp_path / "req.yaml"
    f.write_text(yaml.safe_dump({"op": "add_task", "id": "a1", "task": {
        "id": "T9", "skills": ["driving"], "target": [1, 2], "robots": 2}}))
    req = read_request(f"@{f}")
    assert isinstance(req, AddTask) and req.id == "a1" and req.task.robots.count == 2
    f.write_text("op: robot_out\n")
    with pytest.raises(InputError) as e:
        read_request(f"@{f}")
    assert str(e.value) == f"{f}: robot: Field required"
    with pytest.raises(InputError) as e:
        read_request(f"@{tmp_path / 'none.json'}")
    assert "no such file" in str(e.value)


def _delivery(req: Any, acks: dict[str, str], alive: tuple[str, ...],
              refusal: tuple[str, str] = ("", "")) -> Delivery:
    got = {r: Ack(r, s, refusal[0] or None if s == "refused" else None,
                  refusal[1] if s == "refused" else "") for r, s in acks.items()}
    return Delivery(req, got, tuple(sorted(set(alive) - set(acks))), alive)


def test_the_exit_code_comes_from_the_acknowledgements() -> None:
    buf = io.StringIO()
    out = Console(file=buf, width=120)
    out_req = RobotOut(robot="R2", id="o2")
    everyone = ("R1", "R2", "R3")
    assert report(_delivery(out_req, dict.fromkeys(everyone, "applied"), everyone), 5, out) == 0
    assert buf.getvalue() == "o2: robot_out acknowledged by R1, R2, R3 (applied)\n"
    assert report(_delivery(out_req, {"R1": "applied"}, everyone), 5, out) == 1
    assert report(_delivery(out_req, {}, everyone), 5, out) == 1
    assert report(_delivery(out_req, {}, ()), 5, out) == 1         # nobody seen: not done
    add = AddTask(task=Task(id="T1", skills=("driving",), target=(1, 1)), id="a")
    with pytest.raises(InputError) as e:
        report(_delivery(add, {"R1": "refused", "R2": "refused", "R3": "applied"}, everyone,
                         ("task.id", "task 'T1' exists already")), 5, out)
    assert str(e.value) == "request: task.id: task 'T1' exists already (refused by R1, R2)"
    cancel = CancelTask(task="T77", id="c")
    with pytest.raises(InputError) as e:
        report(_delivery(cancel, dict.fromkeys(everyone, "deferred"), everyone), 5, out)
    assert str(e.value) == "request: task: no robot knows task 'T77'"
    some = {"R1": "deferred", "R2": "applied", "R3": "deferred"}
    assert report(_delivery(cancel, some, everyone), 5, out) == 0


# ------------------------------------------------------------------ a live team
LIVE_MISSION = {
    "name": "live-requests", "cpts": "expert", "map": {"bounds": [[-30, -30], [30, 30]]},
    "system": "distributed",
    "robots": [{"id": "R1", "skills": ["driving"], "battery": 3.3, "position": [0, -10],
                "speed": 1.0},
               {"id": "R2", "skills": ["driving"], "battery": 3.2, "position": [10, -10],
                "speed": 1.0},
               {"id": "R3", "skills": ["driving"], "battery": 3.1, "position": [-10, -10],
                "speed": 1.0}],
    # about 35 mission seconds of driving: the team is still at work when the operator comes
    "tasks": [{"id": "T1", "skills": ["driving"], "target": [0, 25], "priority": "high"}],
    # and one addition the world process sends itself, at its mission time
    "requests": [{"at": 3, "op": "add_task", "id": "at-3",
                  "task": {"id": "T8", "skills": ["driving"], "target": [-10, 0]}}],
}
SPEED = 4.0


def _bnmrta_request(team: Team, mission: Path, body: dict[str, Any], name: str,
                    ) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "bnmrta", "request", "--mission", str(mission), "--connect",
         team.endpoint, "--speed", str(SPEED), "--name", name, "--timeout", "20",
         json.dumps(body)], env=team.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True)


@pytest.mark.timeout(120)
def test_a_task_added_with_bnmrta_request_is_completed_by_a_live_team(
        tmp_path: Path, team_box: list[Team]) -> None:
    mission = tmp_path / "m.yaml"
    mission.write_text(yaml.safe_dump(LIVE_MISSION))
    report_dir = tmp_path / "report"
    world_log = tmp_path / "world.log"
    team = start_team(mission, report_dir, speed=SPEED, timeout=80.0, world_log=world_log)
    team_box.append(team)
    wait_line(world_log, r"starts T1", 40, team)
    t9 = {"id": "T9", "skills": ["driving"], "target": [10, 0]}
    add = _bnmrta_request(team, mission, {"op": "add_task", "id": "add-9", "task": t9}, "ops")
    out, err = add.communicate(timeout=60)
    assert add.returncode == 0, (out, err)
    assert out.strip() == "add-9: add_task acknowledged by R1, R2, R3 (applied)"
    # two operators at once: the same task id with another target, and an unknown task
    clash = _bnmrta_request(team, mission, {"op": "add_task", "id": "add-9b",
                                            "task": {**t9, "target": [-10, 0]}}, "ops2")
    unknown = _bnmrta_request(team, mission, {"op": "cancel_task", "task": "T77"}, "ops3")
    c_out, c_err = clash.communicate(timeout=60)
    u_out, u_err = unknown.communicate(timeout=60)
    assert clash.returncode == 2, (c_out, c_err)
    assert c_err.strip().splitlines()[-1] == (
        "error: request: task.id: task 'T9' exists already (refused by R1, R2, R3)")
    assert unknown.returncode == 2, (u_out, u_err)
    assert u_err.strip().splitlines()[-1] == "error: request: task: no robot knows task 'T77'"
    assert team.world.wait(timeout=70) == 0
    summary = json.loads((report_dir / "live.json").read_text())
    assert summary["success"] and set(summary["completed"]) == {"T1", "T8", "T9"}
    assert all(len(ts) == 1 for ts in summary["completed"].values())
    assert any(step.get("T9") == ["R2"] for step in summary["allocation_sequence"])
    assert any(step.get("T8") == ["R3"] for step in summary["allocation_sequence"])
    events = json.loads((report_dir / "timeline.json").read_text())
    added = sorted((e["task"], e["robot"]) for e in events if e["kind"] == "task_added")
    assert added == [("T8", "R1"), ("T8", "R2"), ("T8", "R3"),
                     ("T9", "R1"), ("T9", "R2"), ("T9", "R3")]
    sent = next(e for e in events if e["kind"] == "request_sent")
    assert (sent["sender"], sent["request"]) == ("operator/scheduled", "at-3")
    assert 3.0 <= sent["t"] < 3.5
    text = (report_dir / "summary.md").read_text()
    assert "| T8 (added at run time) |" in text and "| T9 (added at run time) |" in text
