"""Whole missions live: the world and every robot as processes on loopback (issue 6).

Each test starts a team with `bnmrta.mission.team.start_team` (fresh team key, free port), runs
mission time 4x faster than the wall clock so a mission takes seconds, and kills every process
it started in a `finally`. Compared against the simulated runtime on the same mission and seed.
"""

from __future__ import annotations

import re
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from bnmrta.cli.live import launch_command
from bnmrta.core.domain import Mission
from bnmrta.io.mission_file import load_mission
from bnmrta.mission.protocol import mission_key
from bnmrta.mission.simulate import run_mission
from bnmrta.mission.team import Team, start_team
from bnmrta.runtime.base import Message
from bnmrta.runtime.live import LiveRuntime, TransportConfig
from bnmrta.runtime.wire import KEY_ENV
from tests.conftest import WALL_CLOCK
from tests.runtime.conftest import Spawner

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = ROOT / "missions"
CH9 = MISSIONS / "ch9_search_and_rescue.yaml"
SPEED = 4.0
pytestmark = [pytest.mark.timeout(90), WALL_CLOCK]


def mission(name: str) -> tuple[Path, Mission]:
    path = MISSIONS / name
    if not path.exists():
        pytest.skip(f"{path.name} is not in the repository yet")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        return path, load_mission(path)


def simulated(m: Mission) -> tuple[list[dict[str, list[str]]], float]:
    """The simulation's allocation sequence and mission duration."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        result = run_mission(m)
    assert result.success, result.verdict
    seq = [{t: list(rs) for t, rs in step.items()} for step in result.allocation_sequence()]
    return seq, result.end_time


def wait_line(path: Path, pattern: str, timeout: float, team: Team) -> re.Match[str]:
    """The first line of `path` matching `pattern`, within `timeout` s (and while the world
    process runs)."""
    rx = re.compile(pattern)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists():
            for line in path.read_text(errors="replace").splitlines():
                m = rx.search(line)
                if m:
                    return m
        if team.world.poll() is not None:
            break
        time.sleep(0.05)
    text = path.read_text(errors="replace")[-3000:] if path.exists() else ""
    raise AssertionError(f"no line matching {pattern!r} in {path.name}; tail:\n{text}")


def finish(team: Team, report: Path, timeout: float = 75.0) -> dict[str, Any]:
    """Wait for the world process to end the mission; its live summary."""
    import json

    code = team.world.wait(timeout=timeout)
    summary: dict[str, Any] = json.loads((report / "live.json").read_text())
    summary["exit_code"] = code
    return summary


@pytest.fixture
def team_box() -> Iterator[list[Team]]:
    """Holds the team a test starts; kills whatever is left of it afterwards."""
    box: list[Team] = []
    try:
        yield box
    finally:
        for t in box:
            t.close(grace=5.0)
        for t in box:
            assert all(p.poll() is not None for p in t.all()), "a process survived"


def test_launch_matches_simulation_and_ignores_a_rogue(
    tmp_path: Path, team_box: list[Team], spawn: Spawner
) -> None:
    """The mission over seven processes ends with the allocations of the simulation, while a
    process without the team key injects CFPs, bids and awards on the agents' own topics."""
    path, m = mission(CH9.name if CH9.exists() else "ch8_distributed.yaml")
    expected, duration = simulated(m)
    # About 15 s of wall time, but never so fast that a loaded machine's pauses look like
    # silent agents (heartbeat timeouts are 3.5 mission seconds).
    speed = min(8.0, max(SPEED, duration / 15.0))
    report = tmp_path / "report"
    team = start_team(path, report, speed=speed, timeout=60.0, world_log=tmp_path / "world.log")
    team_box.append(team)
    wait_line(tmp_path / "world.log", r"released|MRTA process", 40, team)  # under way
    rogue = spawn.start("rogue", "--mission", mission_key(m), "--node", "rogue",
                        "--connect", team.endpoint, "--count", "100", "--interval", "0.05",
                        "--topics", "mrta/cfp,mrta/bid,mrta/award", "--victim", "R1/auctioneer",
                        "--lifetime", "40", key=None)
    rogue.expect(lambda e: e["ev"] == "ready", 20, "rogue ready")
    summary = finish(team, report)
    assert summary["exit_code"] == 0 and summary["success"], summary["verdict"]
    assert summary["allocation_sequence"] == expected
    # The rogue was heard and refused by the team, and each refusal logged.
    assert summary["rejected"].get("bad signature", 0) > 0, summary["rejected"]
    assert summary["rejected"].get("unsigned", 0) > 0, summary["rejected"]
    logs = "\n".join(p.read_text() for p in (report / "logs").glob("R*.log"))
    assert re.search(r"rejected message from 'rogue[^']*' on bnmrta/\S+/mrta/(cfp|award)"
                     r": (bad signature|unsigned)", logs)
    assert "bad liveliness token" in logs
    # The same report as `bnmrta run`.
    for f in ("summary.md", "timeline.json", "timeline.csv", "processes.json", "paths.png",
              "gantt.png", "records.sqlite"):
        assert (report / f).exists(), f


def test_kill9_robot_mid_task_is_reallocated_and_a_restart_rejoins(
    tmp_path: Path, team_box: list[Team]
) -> None:
    path, _ = mission("ch8_centralized.yaml")
    report = tmp_path / "report"
    world_log = tmp_path / "world.log"
    team = start_team(path, report, speed=SPEED, timeout=70.0, world_log=world_log)
    team_box.append(team)
    wait_line(world_log, r"R3 starts T1", 40, team)
    time.sleep(0.3)
    team.kill9("R3")
    # Silent past the liveness timeout, R3 loses T1 to another camera robot.
    taker = wait_line(world_log, r"(R[12]) starts T1", 40, team).group(1)
    team.start_robot("R3")  # the same knowledge base: it rejoins
    summary = finish(team, report)
    assert summary["exit_code"] == 0 and summary["success"], summary["verdict"]
    assert list(summary["crashed"]) == ["R3"] and list(summary["rejoined"]) == ["R3"]
    assert any(step.get("T1") == [taker] for step in summary["allocation_sequence"])
    assert all(len(times) == 1 for times in summary["completed"].values())
    assert "rejoining from the knowledge base" in (report / "logs" / "R3.log").read_text()
    # Liveliness told the auctioneer at once: T1 was re-offered well before the agents' own
    # silence timeout (7 mission seconds without a pose) would have.
    import json

    crash = summary["crashed"]["R3"][0]
    again = next(p for p in json.loads((report / "processes.json").read_text())
                 if p["t"] > crash and "T1" in p["assignments"])
    assert again["assignments"]["T1"] == [taker]
    assert again["t"] - crash < 7.0 - 1.0, (crash, again["t"])


@pytest.mark.parametrize("topology", ["mesh", "router"])
def test_kill9_auctioneer_mid_auction_mission_completes(
    tmp_path: Path, team_box: list[Team], topology: str
) -> None:
    """The elected auctioneer dies between its CFP and its award: a re-election follows, the
    MRTA process resumes, and no task is awarded twice. Through a router too, where the
    router, not the TCP link to each peer, tells the team that the auctioneer is gone."""
    import json

    path, m = mission("ch8_distributed.yaml")
    report = tmp_path / "report"
    team = start_team(path, report, speed=SPEED, timeout=70.0,
                      world_log=tmp_path / "world.log", topology=topology)
    team_box.append(team)
    assert (team.router is not None) == (topology == "router")
    killed: list[str] = []
    spy = LiveRuntime(mission_key(m), "spy", team.env[KEY_ENV].encode(),
                      transport=TransportConfig(connect=[team.endpoint]))

    def on_cfp(msg: Message) -> None:
        # the second MRTA process (tasks T2 and T4 released at t=4): kill at its CFP
        if not killed and msg.content.get("round") == 2:
            killed.append(str(msg.content["auctioneer"]))
            team.kill9(killed[0])

    spy.subscribe("spy/watch", "mrta/cfp", on_cfp)
    try:
        spy.start()
        summary = finish(team, report)
    finally:
        spy.close()
    assert killed == ["R1"]
    assert summary["exit_code"] == 0 and summary["success"], summary["verdict"]
    assert list(summary["crashed"]) == ["R1"]
    events = json.loads((report / "timeline.json").read_text())
    events = events["events"] if isinstance(events, dict) else events
    announced = {e["process"] for e in events if e["kind"] == "announcement"}
    allocated = {e["process"] for e in events if e["kind"] == "allocation"}
    assert "2:R1" in announced and "2:R1" not in allocated  # it died mid-auction
    assert any(e["kind"] == "auctioneer_elected" and e["robot"] != "R1" for e in events)
    assert summary["auctioneers"][-1] != "R1"
    assert all(len(times) == 1 for times in summary["completed"].values())
    done = {t for step in summary["allocation_sequence"] for t in step}
    assert done == {t.id for t in m.tasks}


def test_launch_command_leaves_no_process_behind(tmp_path: Path) -> None:
    """Through a router (the world and robots its clients): the router goes too."""
    import json
    import subprocess

    path, m = mission("ch8_centralized.yaml")
    code = launch_command(path, tmp_path / "rep", speed=SPEED, timeout=60.0, topology="router")
    assert code == 0
    summary = json.loads((tmp_path / "rep" / "live.json").read_text())
    assert summary["success"]
    assert {t for step in summary["allocation_sequence"] for t in step} == {t.id for t in m.tasks}
    assert "router" in (tmp_path / "rep" / "logs" / "router.log").read_text()
    logs = tmp_path / "rep" / "logs"
    assert all("zenoh mode client" in (logs / f"{r.id}.log").read_text() for r in m.robots)
    router_log = (logs / "router.log").read_text()
    endpoint = re.search(r"listening on (tcp/[0-9.]+:[0-9]+)", router_log)
    assert endpoint is not None, router_log
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True, timeout=10)
    assert str(tmp_path) not in ps.stdout
    # this team's router (its own endpoint: other teams on the machine are not ours to judge)
    assert f"router --listen {endpoint.group(1)}" not in ps.stdout



def with_crash(tmp_path: Path, name: str, robot: str, at: float) -> Path:
    """The shipped mission `name` with `{at: AT, kind: crash, robot: ROBOT}`, as a file."""
    src, _ = mission(name)
    path = tmp_path / f"crash-{robot}.yaml"
    path.write_text(src.read_text() + f"faults: [{{at: {at:g}, kind: crash, robot: {robot}}}]\n")
    return path


def launched(tmp_path: Path, team_box: list[Team], path: Path) -> tuple[Team, Path]:
    """The team of mission file `path` started (4x speed), and its report folder."""
    report = tmp_path / "report"
    team = start_team(path, report, speed=SPEED, timeout=80.0, world_log=tmp_path / "world.log")
    team_box.append(team)
    return team, report


def test_a_crash_fault_kills_the_robot_s_process_at_its_mission_time(
    tmp_path: Path, team_box: list[Team]
) -> None:
    """`{at: 3, kind: crash, robot: R3}` in the mission file: at mission time 3 the world has
    Robot 3's process killed (SIGKILL: no report, no cleanup), the team notices through
    liveliness and another camera robot does Task 1."""
    import json

    team, report = launched(tmp_path, team_box, with_crash(tmp_path, "ch8_centralized.yaml",
                                                           "R3", 3.0))
    summary = finish(team, report)
    assert summary["exit_code"] == 0 and summary["success"], summary["verdict"]
    assert team.robots["R3"].wait(timeout=5) == -9
    assert list(summary["crashed"]) == ["R3"]
    (crashed_at,) = summary["crashed"]["R3"]
    assert 3.0 <= crashed_at < 3.0 + 2.0 * SPEED      # mission seconds; 2 wall s of slack
    assert "crash fault: killing this process" in (report / "logs" / "R3.log").read_text()
    assert summary["allocation_sequence"][0]["T1"] == ["R3"]
    t1 = [step["T1"] for step in summary["allocation_sequence"] if "T1" in step]
    assert t1[-1] != ["R3"]
    assert summary["completed"]["T1"] and all(
        len(times) == 1 for times in summary["completed"].values())
    events = json.loads((report / "timeline.json").read_text())
    events = events["events"] if isinstance(events, dict) else events
    assert not any(e["kind"] == "task_started" and e.get("robot") == "R3" and e["t"] > 3.5
                   for e in events)


def test_the_auctioneer_s_crash_ends_as_in_simulation(
    tmp_path: Path, team_box: list[Team]
) -> None:
    """Item 2, live: Robot 1 (the auctioneer, holding Task 2) crashes at 5 s. Live and
    simulated, the mission completes, Task 2 done by another robot."""
    _, m = mission("ch8_distributed.yaml")
    path = with_crash(tmp_path, "ch8_distributed.yaml", "R1", 5.0)
    team, report = launched(tmp_path, team_box, path)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        sim = run_mission(load_mission(path))
    assert sim.success, sim.verdict
    summary = finish(team, report, timeout=85.0)
    assert summary["exit_code"] == 0 and summary["success"], summary["verdict"]
    assert list(summary["crashed"]) == ["R1"]
    for seq in (summary["allocation_sequence"],
                [{t: list(rs) for t, rs in s.items()} for s in sim.allocation_sequence()]):
        t2 = [step["T2"] for step in seq if "T2" in step]
        assert t2[0] == ["R1"] and t2[-1] != ["R1"]
    assert set(summary["completed"]) == set(sim.completed) == {t.id for t in m.tasks}


def test_a_decentralized_team_elects_a_new_leader_live(
    tmp_path: Path, team_box: list[Team]
) -> None:
    """Item 10 of the issue, live: Team beta's leader, Robot 4, crashes at 3 s; Robot 5 is
    elected its leader and the mission completes."""
    import json

    _, m = mission("ch8_decentralized.yaml")
    team, report = launched(tmp_path, team_box, with_crash(tmp_path, "ch8_decentralized.yaml",
                                                           "R4", 3.0))
    summary = finish(team, report, timeout=85.0)
    assert summary["exit_code"] == 0 and summary["success"], summary["verdict"]
    assert list(summary["crashed"]) == ["R4"]
    events = json.loads((report / "timeline.json").read_text())
    events = events["events"] if isinstance(events, dict) else events
    elected = [(e["robot"], e["team"]) for e in events if e["kind"] == "leader_elected"]
    assert elected == [("R5", "beta")]
    assert set(summary["completed"]) == {t.id for t in m.tasks}
    assert all(len(times) == 1 for times in summary["completed"].values())
