"""Mission files: every shipped mission loads; bad ones give one line naming file and field."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bnmrta.errors import InputError
from bnmrta.io.mission_file import load_mission, mission_schema
from tests.conftest import MISSIONS

GOOD = """\
threshold: 0.05
robots:
  - id: R1
    type: MT
    other_tasks: 1
    skills: [driving, camera]
    skill_condition: {driving: 0.8, camera: 0.9}
    battery: 3.3
    position: [0, -10]
    speed: 2.0
tasks:
  - id: T1
    robots: 1
    skills: [driving, camera]
    target: [20, 20]
    priority: high
    release: start
  - {id: T2, robots: "all:camera", skills: [driving], target: [0, 0], release: "found:T1"}
cpts: expert
map:
  bounds: [[-30, -30], [30, 30]]
  obstacles: [{min: [5, 5], max: [17, 8]}]
costs: {R1: {T1: 7.07}}
"""


def write(tmp_path: Path, text: str, name: str = "m.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_issue_example_loads(tmp_path: Path) -> None:
    m = load_mission(write(tmp_path, GOOD))
    assert m.robots[0].a_state == 1 and m.robots[0].type == "MT"
    assert m.tasks[1].robots.all_with == "camera" and m.tasks[1].release == ("found:T1",)
    assert m.costs == {"R1": {"T1": 7.07}}
    assert [t.id for t in m.released_at_start] == ["T1"]


def test_json_is_accepted(tmp_path: Path) -> None:
    import yaml

    doc = yaml.safe_load(GOOD)
    m = load_mission(write(tmp_path, json.dumps(doc), "m.json"))
    assert m.tasks[0].target == (20.0, 20.0)


def test_every_shipped_mission_loads() -> None:
    files = sorted(MISSIONS.glob("*.yaml"))
    assert len(files) >= 3
    for f in files:
        assert load_mission(f).robots


BAD = [
    ("robots:\n  - {id: R1, skills: [driving], battery: 3}\ntasks: []\n",
     "robots[R1].position: Field required"),
    (GOOD.replace("robots: 1\n", "robots: 0\n"), "tasks[T1].robots: "),
    (GOOD.replace("priority: high", "priority: urgent"), "tasks[T1].priority: Input should be"),
    (GOOD.replace("skills: [driving, camera]\n    target", "skills: [driving, laser]\n    target"),
     "unknown skill 'laser'"),
    (GOOD.replace("id: T2", "id: T1"), "duplicate task id 'T1'"),
    (GOOD.replace("release: \"found:T1\"", "release: \"found:T9\""),
     "release names unknown task 'T9'"),
    (GOOD.replace("release: start", "release: tomorrow"), "tasks[T1].release: "),
    (GOOD.replace("costs: {R1: {T1: 7.07}}", "costs: {R7: {T1: 7.07}}"), "unknown robot 'R7'"),
    (GOOD.replace("threshold: 0.05", "threshold: 2"), "threshold: Input should be less than 1"),
    (GOOD.replace("cpts: expert", "cpts: expert\nbogus: 1"), "bogus: Extra inputs"),
    (GOOD.replace("camera: 0.9}", "camera: 0.9, arm: 0.5}"),
     "skill_condition names 'arm', which the robot does not have"),
    (GOOD.replace("max: [17, 8]", "max: [1, 1]"), "must be below max"),
    ("- just a list\n", "a mission must be a mapping"),
    ("robots: [\n", "line 2: invalid YAML"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_bad_mission_is_one_line_naming_file_and_field(tmp_path: Path, text: str,
                                                       message: str) -> None:
    p = write(tmp_path, text)
    with pytest.raises(InputError) as e:
        load_mission(p)
    line = str(e.value)
    assert line.startswith(str(p) + ": ")
    assert message in line
    assert "\n" not in line


def test_schema_is_json_schema() -> None:
    schema = json.loads(mission_schema())
    assert set(schema["required"]) == {"robots", "tasks"}
    assert "threshold" in schema["properties"]


def test_cli_bad_input_exit_2_without_traceback(tmp_path: Path) -> None:
    p = write(tmp_path, GOOD.replace("priority: high", "priority: urgent"))
    r = subprocess.run([sys.executable, "-m", "bnmrta.cli", "rates", str(p)],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"error: {p}: tasks[T1].priority: Input should be 'high', 'medium' or 'low'"]
    assert r.stdout == ""


def test_cli_rates_json_table_8_11() -> None:
    r = subprocess.run([sys.executable, "-m", "bnmrta.cli", "rates",
                        str(MISSIONS / "ch8_distributed.yaml"), "--json"],
                       capture_output=True, text=True, check=True)
    data = json.loads(r.stdout)
    assert data["robots"] == ["R1", "R2", "R3", "R4", "R5", "R6"]
    assert data["tasks"] == ["T1", "T3"]
    assert [round(v, 6) for v in data["success_rate"][2]] == [0.662591, 0.028283]
    assert "thesis-as-run" in r.stderr and r.stderr.startswith("warning: ")


def test_cli_bad_cpts_exit_2(tmp_path: Path) -> None:
    p = write(tmp_path, GOOD)
    r = subprocess.run([sys.executable, "-m", "bnmrta.cli", "rates", str(p), "--cpts",
                        "nonesuch"], capture_output=True, text=True, check=False)
    assert r.returncode == 2
    assert r.stderr.startswith("error: nonesuch: cpts: no table set of that name")



CYCLIC = """\
robots:
  - {id: R1, skills: [driving], battery: 3.3, position: [0, 0]}
tasks:
  - {id: T1, skills: [driving], target: [6, 8]}
  - {id: T2, skills: [driving], target: [3, 8], release: [t=2, "completed:T3"]}
  - {id: T3, skills: [driving], target: [3, 2], release: "found:T2"}
  - {id: T4, skills: [driving], target: [1, 2], release: "released:T3"}
"""


def test_a_release_cycle_is_one_line_and_exit_2_before_any_run(tmp_path: Path) -> None:
    # T2 waits on T3 and T3 on T2: before the check `bnmrta run` said "all tasks completed"
    p = write(tmp_path, CYCLIC)
    with pytest.raises(InputError) as e:
        load_mission(p)
    assert str(e.value) == f"{p}: tasks[T2].release: T2 -> T3 -> T2 can never be released"
    r = subprocess.run([sys.executable, "-m", "bnmrta.cli", "run", str(p), "--report",
                        str(tmp_path / "rep")], capture_output=True, text=True, check=False)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines() == [f"error: {e.value}"]
    assert list(tmp_path.iterdir()) == [p]
