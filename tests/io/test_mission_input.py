"""Mission files that used to give a traceback, a hang or a silent misreading (issue 13, items 6,
8, 9 and 12): each is now one `InputError` naming the file and the field, a bounded load, or a
warning naming the task."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from bnmrta.core.domain import COORDINATE_LIMIT, Mission
from bnmrta.errors import InputError, UnstaffableTaskWarning
from bnmrta.io.mission_file import load_mission
from bnmrta.world.grid import mission_grid

BASE = """\
name: hardening
seed: 0
map:
  bounds: [[-30, -30], [30, 30]]
  resolution: 1.0
  obstacles: [{min: [5, 5], max: [17, 8]}]
robots:
  - {id: R1, skills: [driving, camera], battery: 3.3, position: [0, -10]}
  - {id: R2, skills: [driving, arm], battery: 3, position: [0, 10]}
tasks:
  - {id: T1, robots: 1, skills: [driving, camera], target: [20, 20]}
  - {id: T2, robots: 1, skills: [driving, arm], target: [-20, 20], deliver_to: [0, 0]}
"""
NO_MAP = BASE[:BASE.index("map:")] + BASE[BASE.index("robots:\n"):]


def write(tmp_path: Path, text: str, name: str = "m.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def error_of(tmp_path: Path, text: str) -> InputError:
    p = write(tmp_path, text)
    with pytest.raises(InputError) as e:
        load_mission(p)
    assert e.value.source == str(p)
    assert "\n" not in str(e.value)
    return e.value


BAD = [
    # item 6: targets off the map or in an obstacle, non-finite and absurd coordinates
    ("target: [20, 20]", "target: [99, 20]", "tasks[T1].target", "is outside the map bounds"),
    ("target: [20, 20]", "target: [10, 6]", "tasks[T1].target", "inside a known obstacle"),
    ("target: [20, 20]", "target: [17.4, 6]", "tasks[T1].target", "inside a known obstacle"),
    ("deliver_to: [0, 0]", "deliver_to: [0, 99]", "tasks[T2].deliver_to", "outside the map"),
    ("deliver_to: [0, 0]", "deliver_to: [10, 6]", "tasks[T2].deliver_to", "known obstacle"),
    ("position: [0, -10]", "position: [50, -10]", "robots[R1].position", "outside the map"),
    ("position: [0, -10]", "position: [10, 7]", "robots[R1].position", "known obstacle"),
    ("target: [20, 20]", "target: [.nan, 20]", "tasks[T1].target[0]", "finite number"),
    ("target: [20, 20]", "target: [20, -.inf]", "tasks[T1].target[1]", "finite number"),
    ("position: [0, -10]", "position: [1e308, -10]", "robots[R1].position[0]",
     "coordinate 1e+308 is outside +-1e+06 inches"),
    ("[[-30, -30], [30, 30]]", "[[-1e308, -30], [1e308, 30]]", "map.bounds[0][0]",
     "is outside +-1e+06"),
    ("resolution: 1.0", "resolution: 1e-6", "map.resolution",
     "3,600,000,120,000,001 lattice points in the planning grid (bounds [[-30.0, -30.0], "
     "[30.0, 30.0]] at resolution 1e-06) is over the limit of 1,000,000; raise it with the "
     "environment variable BNMRTA_MAX_GRID_CELLS or coarsen the resolution"),
    ("resolution: 1.0", "resolution: 5e-324", "map.resolution", "lattice points"),
    ("position: [0, -10]}", "position: [0, -10], speed: .inf}", "robots[R1].speed",
     "finite number"),
    ("target: [20, 20]}", "target: [20, 20], work_time: .inf}", "tasks[T1].work_time",
     "finite number"),
    ("seed: 0", "seed: -1", "seed", "greater than or equal to 0"),
    ("seed: 0", "seed: 9223372036854775808", "seed", "less than or equal to"),
    # item 12: strings and numbers are not booleans or numbers; non-finite times; no tasks
    ("seed: 0", 'threshold: "0.05"', "threshold", "Input should be a valid number"),
    ("seed: 0", "threshold: true", "threshold", "Input should be a valid number"),
    ("seed: 0", 'seed: "3"', "seed", "Input should be a valid integer"),
    ("position: [0, -10]}", 'position: [0, -10], failed: "yes"}', "robots[R1].failed",
     "Input should be a valid boolean"),
    ("position: [0, -10]}", "position: [0, -10], failed: 1}", "robots[R1].failed",
     "Input should be a valid boolean"),
    ("battery: 3.3", 'battery: "3.3"', "robots[R1].battery", "valid number"),
    ("position: [0, -10]", 'position: ["0", -10]', "robots[R1].position[0]", "valid number"),
    ("position: [0, -10]}", 'position: [0, -10], other_tasks: "1"}', "robots[R1].other_tasks",
     "valid integer"),
    ("position: [0, -10]}", "position: [0, -10], other_tasks: 1.5}", "robots[R1].other_tasks",
     "valid integer"),
    ("target: [20, 20]}", 'target: [20, 20], target_present: "no"}',
     "tasks[T1].target_present", "valid boolean"),
    ("robots: 1, skills: [driving, camera]", 'robots: "2", skills: [driving, camera]',
     "tasks[T1].robots", "robots must be a positive integer or 'all:SKILL', not '2'"),
    ("robots: 1, skills: [driving, camera]", "robots: 2.0, skills: [driving, camera]",
     "tasks[T1].robots", "robots must be a positive integer"),
    ("target: [20, 20]}", 'target: [20, 20], release: "t=١٢"}', "tasks[T1].release",
     "release must be"),
    ("target: [20, 20]}", f'target: [20, 20], release: "t={"9" * 400}"}}',
     "tasks[T1].release", "release must be"),
    ("max: [17, 8]}", 'max: [17, 8], known: "false"}', "map.obstacles[0].known",
     "valid boolean"),
    ("seed: 0", "seed: 0\nfaults: [{at: .inf, kind: robot_failure, robot: R1}]",
     "faults[0].at", "finite number"),
    ("seed: 0", "seed: 0\nworld: {time_limit: .inf}", "world.time_limit", "finite number"),
    ("seed: 0", "seed: 0\nworld: {tick: 1e-9}", "world.tick", "greater than or equal to 0.01"),
    ("seed: 0", "seed: 0\ncosts: {R1: {T1: .inf}}", "costs.R1.T1", "finite number"),
    ("seed: 0", "seed: 0\nnetwork: {delay: .nan}", "network.delay", "finite number"),
    ("robots: 1, skills: [driving, camera]", "robots: 2000000, skills: [driving, camera]",
     "tasks[T1].robots", "at most 1,000,000 robots"),
    ("seed: 0", "seed: 1\nseed: 2", "line 3", "invalid YAML: found duplicate key 'seed'"),
]


@pytest.mark.parametrize(("old", "new", "field", "message"), BAD)
def test_bad_value_is_one_line_naming_file_and_field(tmp_path: Path, old: str, new: str,
                                                     field: str, message: str) -> None:
    assert old in BASE
    e = error_of(tmp_path, BASE.replace(old, new, 1))
    assert (e.field, message in e.message) == (field, True), str(e)


def test_a_mission_without_tasks_is_refused(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE.split("tasks:")[0] + "tasks: []\n")
    assert e.field == "tasks"
    assert e.message.startswith("a mission needs at least one task")


def test_without_a_map_the_open_area_is_bounded_and_covers_deliveries(tmp_path: Path) -> None:
    e = error_of(tmp_path, NO_MAP.replace("position: [0, -10]", "position: [900000, -900000]"))
    assert e.field == "map"
    assert "lattice points in the planning grid of the open area around robots and targets " \
           "(no map given)" in e.message
    # a delivery point widens the open area the planner covers, as targets do
    far = load_mission(write(tmp_path, NO_MAP.replace("deliver_to: [0, 0]",
                                                      "deliver_to: [0, 99]")))
    assert far.planning_map().bounds == ((-25, -15), (25, 104))
    assert mission_grid(far).spec.bounds == far.planning_map().bounds


def test_json_is_as_strict_as_yaml(tmp_path: Path) -> None:
    import yaml

    doc = yaml.safe_load(BASE)
    doc["threshold"] = "0.05"
    with pytest.raises(InputError, match=r"m\.json: threshold: Input should be a valid number"):
        load_mission(write(tmp_path, json.dumps(doc), "m.json"))
    doc["threshold"] = 0.05
    text = json.dumps(doc).replace('"seed": 0', '"seed": 0, "seed": 1')
    with pytest.raises(InputError, match="invalid JSON: duplicate key 'seed'"):
        load_mission(write(tmp_path, text, "m.json"))


GOOD = [
    ("battery: 3.3", "battery: 3"),                       # an int where a float is expected
    ("resolution: 1.0", "resolution: 1e-1"),              # YAML 1.2 exponent without a dot
    ("robots: 1, skills: [driving, camera]", 'robots: "all:camera", skills: [driving, camera]'),
    ("position: [0, -10]}", "position: [0, -10], failed: no}"),    # a YAML boolean
    ("seed: 0", "seed: 0\nthreshold: 0"),
]


@pytest.mark.parametrize(("old", "new"), GOOD)
def test_what_users_write_still_loads(tmp_path: Path, old: str, new: str) -> None:
    m = load_mission(write(tmp_path, BASE.replace(old, new, 1)))
    assert m.robots[1].battery == 3.0 and isinstance(m.robots[1].battery, float)
    assert m.tasks[1].target == (-20.0, 20.0) and m.tasks[1].deliver_to == (0.0, 0.0)


def test_values_as_read() -> None:
    m = Mission.model_validate({
        "robots": [{"id": "R1", "skills": ["driving"], "battery": 3, "position": [1, 2]}],
        "tasks": [{"id": "T1", "robots": 2, "skills": ["driving"], "target": (3, 4.5)}]})
    assert m.robots[0].position == (1.0, 2.0) and m.tasks[0].robots.count == 2
    assert COORDINATE_LIMIT == 1e6


def test_file_size_and_counts_are_bounded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = write(tmp_path, BASE)
    monkeypatch.setenv("BNMRTA_MAX_FILE_BYTES", "100")
    with pytest.raises(InputError) as e:
        load_mission(p)
    assert str(e.value) == (f"{p}: 101 bytes or more is over the limit of 100; raise it with "
                            "the environment variable BNMRTA_MAX_FILE_BYTES")
    monkeypatch.delenv("BNMRTA_MAX_FILE_BYTES")
    monkeypatch.setenv("BNMRTA_MAX_ROBOTS", "1")
    with pytest.raises(InputError) as e:
        load_mission(p)
    assert str(e.value) == (f"{p}: robots: 2 robots is over the limit of 1; raise it with the "
                            "environment variable BNMRTA_MAX_ROBOTS")
    monkeypatch.setenv("BNMRTA_MAX_ROBOTS", "2")
    monkeypatch.setenv("BNMRTA_MAX_TASKS", "1")
    with pytest.raises(InputError, match="tasks: 2 tasks is over the limit of 1; raise it with "
                                         "the environment variable BNMRTA_MAX_TASKS"):
        load_mission(p)
    monkeypatch.setenv("BNMRTA_MAX_TASKS", "lots")
    with pytest.raises(InputError) as e:
        load_mission(p)
    assert str(e.value) == "BNMRTA_MAX_TASKS: must be a positive whole number, not 'lots'"
    monkeypatch.setenv("BNMRTA_MAX_TASKS", "2")
    monkeypatch.setenv("BNMRTA_MAX_GRID_CELLS", "3720")   # the map has 61 x 61 = 3721
    with pytest.raises(InputError, match=r"map\.resolution: 3,721 lattice points"):
        load_mission(p)
    monkeypatch.setenv("BNMRTA_MAX_GRID_CELLS", "3721")
    assert len(load_mission(p).robots) == 2


def test_a_file_of_gigabytes_is_not_read_whole(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("BNMRTA_MAX_FILE_BYTES", "1000")
    with pytest.raises(InputError, match="/dev/zero: 1,001 bytes or more is over the limit"):
        load_mission("/dev/zero")
    with pytest.raises(InputError, match="is a directory, not a file"):
        load_mission(tmp_path)


def test_non_utf8_and_alias_bombs_are_one_line(tmp_path: Path) -> None:
    p = tmp_path / "m.yaml"
    p.write_bytes(BASE.encode() + b"# caf\xe9\n")
    with pytest.raises(InputError) as e:
        load_mission(p)
    assert str(e.value) == (f"{p}: line 13: not UTF-8 text (byte 0xe9 at offset "
                            f"{len(BASE) + 5})")
    bomb = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"{c}: &{c} [{', '.join(['*' + p_] * 10)}]\n" for p_, c in zip("abcdefg", "bcdefgh",
                                                                         strict=True))
    with pytest.raises(InputError, match="expands to more than"):
        load_mission(write(tmp_path, BASE + "extra:\n  " + bomb.replace("\n", "\n  ")))
    with pytest.raises(InputError, match=r"nested too deeply|maximum nesting depth"):
        load_mission(write(tmp_path, "extra: " + "[" * 20000 + "]" * 20000 + "\n"))


def test_lookups_by_id_follow_model_copy() -> None:
    m = Mission.model_validate({
        "robots": [{"id": f"R{i}", "skills": ["driving"], "battery": 3, "position": [i, 0]}
                   for i in range(5)],
        "tasks": [{"id": "T1", "skills": ["driving"], "target": [0, 1]}]})
    assert m.robot("R3").position == (3.0, 0.0)
    moved = m.model_copy(update={"robots": tuple(
        r.model_copy(update={"position": (9.0, 9.0)}) for r in m.robots)})
    assert moved.robot("R3").position == (9.0, 9.0) and m.robot("R3").position == (3.0, 0.0)
    assert moved.task("T1") is m.tasks[0]
    assert m == Mission.model_validate(m.model_dump())   # the index is not part of equality
    with pytest.raises(KeyError):
        m.robot("R9")


# --------------------------------------------------------------------------- item 9: staffing
STAFF = [
    ("robots: 1, skills: [driving, camera]", "robots: 7, skills: [driving, camera]",
     "tasks[T1].robots: task T1 needs 7 robots; the mission has 2 robots working"),
    ("robots: 1, skills: [driving, arm]", "robots: 2, skills: [driving, arm]",
     "tasks[T2].robots: task T2 needs 2 robots with driving, arm; only 1 robot has them"),
    ("skills: [driving, arm], target", "skills: [driving, arm, sensor], target",
     "tasks[T2].robots: task T2 needs 1 robot with driving, arm, sensor; no working robot "
     "has them"),
    ("battery: 3, position: [0, 10]}", "battery: 3, position: [0, 10], failed: true}",
     "tasks[T2].robots: task T2 needs 1 robot with driving, arm; no working robot has them"),
    ("robots: 1, skills: [driving, arm]", 'robots: "all:sensor", skills: [driving, arm]',
     "tasks[T2].robots: task T2 takes every working robot with 'sensor', and there is none"),
]


@pytest.mark.parametrize(("old", "new", "message"), STAFF)
def test_a_team_larger_than_the_team_is_a_warning_or_strict_error(
        tmp_path: Path, old: str, new: str, message: str) -> None:
    p = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.warns(UnstaffableTaskWarning) as caught:
        m = load_mission(p)
    assert [str(w.message) for w in caught] == [f"{p}: {message}: it can never be staffed"]
    assert len(m.tasks) == 2
    with pytest.raises(InputError) as e:
        load_mission(p, strict=True)
    assert str(e.value) == f"{p}: {message}: it can never be staffed"


def test_four_arm_robots_when_three_exist(tmp_path: Path) -> None:
    robots = "".join(f"  - {{id: A{i}, skills: [driving, arm], battery: 3.3, position: [{i}, 0]}}\n"
                     for i in range(3))
    text = (BASE[:BASE.index("robots:\n")] + "robots:\n" + robots + "tasks:\n"
            "  - {id: T1, robots: 4, skills: [driving, arm], target: [1, 1]}\n"
            "  - {id: T2, robots: 3, skills: [driving, arm], target: [2, 2]}\n")
    p = write(tmp_path, text)
    with pytest.warns(UnstaffableTaskWarning) as caught:
        load_mission(p)
    assert [str(w.message) for w in caught] == [
        f"{p}: tasks[T1].robots: task T1 needs 4 robots; the mission has 3 robots working: "
        "it can never be staffed"]


def test_a_staffable_mission_loads_without_warnings(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_mission(write(tmp_path, BASE), strict=True)


# --------------------------------------------------------------------------- through the CLI
def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "bnmrta.cli", *args], capture_output=True,
                          text=True, check=False, timeout=120)


def test_cli_one_line_exit_2(tmp_path: Path) -> None:
    for i, (old, new) in enumerate([("resolution: 1.0", "resolution: 1e-6"),
                                    ("position: [0, -10]", "position: [1e308, -10]"),
                                    ("target: [20, 20]", "target: [10, 6]")]):
        p = write(tmp_path, BASE.replace(old, new), f"m{i}.yaml")
        r = run_cli("allocate", str(p))
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: {p}: "), r.stderr
        assert r.stdout == ""


def test_cli_prints_the_staffing_warning_as_one_line(tmp_path: Path) -> None:
    p = write(tmp_path, BASE.replace("robots: 1, skills: [driving, camera]",
                                     "robots: 7, skills: [driving, camera]"))
    r = run_cli("allocate", str(p))
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip().splitlines() == [
        f"warning: {p}: tasks[T1].robots: task T1 needs 7 robots; the mission has 2 robots "
        "working: it can never be staffed"]
    assert "every task allocated" not in r.stdout
    assert "Task 1: unallocated (cannot be staffed: needs 7 robots, 1 above the threshold)" \
        in r.stdout
