"""The console of a live team: six robot processes and the world launched with `--serve`
(`bnmrta.mission.team.start_team`), and a console joining them from this process.

A task posted to the world's API is awarded to a robot and started; kill -9 of that robot's
process gets the task re-allocated to another robot, visible in the API, and completed once.
A console that joins the running team (`JoinedTeam`, with the team key) sees the same tasks,
and a request sent through it reaches the robots.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from bnmrta.mission.team import Team, free_loopback_port, start_team
from bnmrta.runtime.wire import KEY_ENV
from bnmrta.serve.app import create_app
from bnmrta.serve.join import JoinedTeam
from tests.conftest import MISSIONS, WALL_CLOCK

TOKEN = "live-console-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
SPEED = 4.0
pytestmark = [pytest.mark.timeout(240), WALL_CLOCK]


def until(what: Callable[[], Any], timeout: float, why: str) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            got = what()
        except httpx.HTTPError:
            got = None
        if got:
            return got
        time.sleep(0.1)
    raise AssertionError(f"not within {timeout} s: {why}")


@pytest.fixture
def team(tmp_path: Path) -> Iterator[tuple[Team, str, Path]]:
    port = free_loopback_port()
    report = tmp_path / "report"
    team = start_team(MISSIONS / "ch8_distributed.yaml", report, speed=SPEED, timeout=150.0,
                      world_log=tmp_path / "world.log", console=("127.0.0.1", port),
                      console_token=TOKEN)
    try:
        yield team, f"http://127.0.0.1:{port}", report
    finally:
        team.close(grace=5.0)
        assert all(p.poll() is not None for p in team.all()), "a process survived"


def test_a_posted_task_is_awarded_reallocated_after_kill9_and_completed(
        team: tuple[Team, str, Path], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    t, url, report = team
    api = httpx.Client(base_url=url, timeout=10)

    def task(tid: str) -> dict[str, Any] | None:
        r = api.get(f"/api/tasks/{tid}")
        return r.json() if r.status_code == 200 else None

    state = until(lambda: api.get("/api/state").json(), 60, "the console answers")
    assert state["mode"] == "live" and state["mission"]["name"] == "ch8-distributed"
    until(lambda: api.get("/api/processes").json(), 60, "the mission runs")

    # a console of another process joins the running team with the team key
    monkeypatch.setenv(KEY_ENV, t.env[KEY_ENV])
    joined = JoinedTeam(MISSIONS / "ch8_distributed.yaml", connect=[t.endpoint]).start()
    try:
        assert joined.synced.wait(30), "the world answered the joined console"

        r = api.post("/api/tasks", headers=AUTH,
                     json={"id": "T9", "skills": ["driving", "arm"], "target": [-25.0, -25.0]})
        assert r.status_code == 202, r.text
        r = api.post("/api/tasks", json={"id": "T10", "skills": ["driving"], "target": [0, 0]})
        assert r.status_code == 401          # no token, nothing sent

        started = until(lambda: (x := task("T9")) and x["status"] == "in progress" and x,
                        60, "T9 awarded and started")
        holder = started["holders"][0]
        assert holder in {"R4", "R5", "R6"}

        # the joined console sees the same task, and its own request reaches the robots
        jsrc = joined.source
        until(lambda: any(x["id"] == "T9" for x in jsrc.part("tasks")), 20, "joined sees T9")
        jclient = _client(jsrc)
        r = jclient.put("/api/tasks/T9/priority", json={"priority": "high"}, headers=AUTH)
        assert r.status_code == 202, r.text
        until(lambda: (x := task("T9")) and x["priority"] == "high", 30,
              "the joined console's priority change reached the robots")

        t.kill9(holder)
        moved = until(lambda: (x := task("T9")) and x["holders"] and
                      x["holders"] != [holder] and x, 60, "T9 re-allocated after kill -9")
        assert moved["holders"][0] in {"R4", "R5", "R6"} - {holder}
        robots = {r["id"]: r for r in api.get("/api/robots").json()}
        assert robots[holder]["status"] == "crashed"
        until(lambda: (x := task("T9")) and x["status"] == "completed", 90, "T9 completed")
        until(lambda: any(x["id"] == "T9" and x["status"] == "completed"
                          for x in jsrc.part("tasks")), 20, "the joined console sees it done")
    finally:
        joined.close()

    code = t.world.wait(timeout=120)
    live = json.loads((report / "live.json").read_text())
    assert code == 0 and live["success"], live["verdict"]
    assert live["completed"]["T9"] and len(live["completed"]["T9"]) == 1
    assert list(live["crashed"]) == [holder]
    assert any(step.get("T9") == [moved["holders"][0]] for step in live["allocation_sequence"])
    assert (report / "run.mcap").exists() and (report / "replay.gif").exists()


def _client(source: Any) -> Any:
    from fastapi.testclient import TestClient

    return TestClient(create_app(source, TOKEN), client=("127.0.0.1", 50000))
