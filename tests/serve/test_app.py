"""The console's REST API and websocket, endpoint by endpoint, against a real simulated run
played on the wall clock (FastAPI's TestClient), and a replayed report: what they answer, and
what they refuse (no token, a bad token, a bad task, an unknown robot or task, a replay)."""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from bnmrta.io.mission_file import load_mission
from bnmrta.mission.simulate import run_mission
from bnmrta.report.mcap import write_mcap
from bnmrta.serve.app import create_app
from bnmrta.serve.replay import ReplaySource
from bnmrta.serve.simulated import SimulatedRun
from tests.conftest import MISSIONS

TOKEN = "console-test-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
LOCAL = ("127.0.0.1", 50000)
pytestmark = pytest.mark.timeout(120)


def mission(name: str = "ch8_distributed.yaml") -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_mission(MISSIONS / name)


def until(what: Callable[[], Any], timeout: float = 30.0, every: float = 0.05) -> Any:
    """`what()` once it is truthy (AssertionError after `timeout` wall seconds)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = what()
        if got:
            return got
        time.sleep(every)
    raise AssertionError(f"not within {timeout} s: {what}")


@pytest.fixture
def sim() -> Iterator[tuple[TestClient, SimulatedRun]]:
    """A simulated ch8 mission at 2x (about 11 wall seconds) and a client of its console."""
    run = SimulatedRun(mission(), speed=2.0).start()
    assert run.started.wait(30)
    client = TestClient(create_app(run.source, TOKEN), client=LOCAL)
    try:
        yield client, run
    finally:
        run.stop()


def task(client: TestClient, tid: str) -> dict[str, Any]:
    r = client.get(f"/api/tasks/{tid}")
    assert r.status_code == 200, r.text
    doc: dict[str, Any] = r.json()
    return doc


# --------------------------------------------------------------------------- reading


def test_page_docs_static_and_openapi(sim: tuple[TestClient, SimulatedRun]) -> None:
    client, _ = sim
    page = client.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert '<canvas id="map"' in page.text and "/static/app.js" in page.text
    assert "new WebSocket" in client.get("/static/app.js").text
    assert "/openapi.json" in client.get("/docs").text
    api = client.get("/openapi.json").json()
    assert api["info"]["title"] == "bnmrta console: ch8-distributed"
    paths = {(m.upper(), p) for p, ops in api["paths"].items() for m in ops}
    assert paths >= {("GET", "/api/state"), ("GET", "/api/mission"), ("GET", "/api/robots"),
                     ("GET", "/api/robots/{rid}"), ("GET", "/api/tasks"),
                     ("GET", "/api/tasks/{tid}"), ("GET", "/api/processes"),
                     ("GET", "/api/events"), ("GET", "/api/console"), ("POST", "/api/tasks"),
                     ("POST", "/api/tasks/{tid}/cancel"), ("PUT", "/api/tasks/{tid}/priority"),
                     ("POST", "/api/robots/{rid}/out-of-service"),
                     ("POST", "/api/robots/{rid}/in-service"), ("POST", "/api/requests")}
    body = api["paths"]["/api/tasks"]["post"]["requestBody"]["content"]["application/json"]
    assert "target" in body["schema"]["properties"]


def test_state_robots_tasks_processes_events(sim: tuple[TestClient, SimulatedRun]) -> None:
    client, run = sim
    m = run.mission
    until(lambda: client.get("/api/processes").json())
    state = client.get("/api/state").json()
    assert state["mode"] == "simulation" and state["mission"]["name"] == m.name
    assert [r["id"] for r in state["robots"]] == [r.id for r in m.robots]
    assert {t["id"] for t in state["tasks"]} == {t.id for t in m.tasks}
    assert state["mission"]["bounds"] == [list(m.map.bounds[0]), list(m.map.bounds[1])]
    first = client.get("/api/processes").json()[0]
    sim_first = run_mission(m).processes[0]    # the same run, unpaced: the same first process
    assert (first["process"], first["assignments"]) == (
        sim_first.process, {t: list(rs) for t, rs in sim_first.assignments.items()})
    assert first["rates"] == [list(r) for r in sim_first.rates]
    r1 = client.get("/api/robots/R1").json()
    assert set(r1) >= {"id", "x", "y", "battery", "status", "task"} and r1["id"] == "R1"
    assert client.get("/api/mission").json()["robots"][0]["id"] == "R1"
    events = client.get("/api/events", params={"limit": 3}).json()
    assert len(events) == 3 and all("kind" in e and "t" in e for e in events)
    assert client.get("/api/console").json()["mode"] == "simulation"


def test_unknown_robot_and_task_are_404_naming_them(sim: tuple[TestClient, SimulatedRun]
                                                    ) -> None:
    client, _ = sim
    r = client.get("/api/robots/R99")
    assert r.status_code == 404 and r.json() == {
        "detail": "robot R99: no such robot in mission ch8-distributed"}
    r = client.get("/api/tasks/T99")
    assert r.status_code == 404 and "task T99" in r.json()["detail"]
    for method, path in [("POST", "/api/robots/R99/out-of-service"),
                         ("POST", "/api/robots/R99/in-service"),
                         ("POST", "/api/tasks/T99/cancel")]:
        r = client.request(method, path, headers=AUTH)
        assert r.status_code == 404, (path, r.text)
    r = client.put("/api/tasks/T99/priority", json={"priority": "high"}, headers=AUTH)
    assert r.status_code == 404


def test_reading_from_another_machine_needs_the_token(sim: tuple[TestClient, SimulatedRun]
                                                      ) -> None:
    client, _ = sim
    remote = TestClient(client.app, client=("192.0.2.7", 40000))
    r = remote.get("/api/state")
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert remote.get("/api/state", headers=AUTH).status_code == 200
    assert remote.get("/api/tasks", params={"token": TOKEN}).status_code == 200
    assert remote.get("/").status_code == 401


# --------------------------------------------------------------------------- refusals


def test_requests_need_the_token(sim: tuple[TestClient, SimulatedRun]) -> None:
    client, _ = sim
    new = {"id": "T9", "skills": ["driving", "arm"], "target": [-20.0, -20.0]}
    calls = [("POST", "/api/tasks", new), ("POST", "/api/tasks/T1/cancel", None),
             ("PUT", "/api/tasks/T1/priority", {"priority": "low"}),
             ("POST", "/api/robots/R1/out-of-service", None),
             ("POST", "/api/robots/R1/in-service", None),
             ("POST", "/api/requests", {"op": "robot_out", "robot": "R1"})]
    for method, path, body in calls:
        r = client.request(method, path, json=body)
        assert r.status_code == 401 and "Authorization: Bearer" in r.json()["detail"], path
        r = client.request(method, path, json=body, headers={"Authorization": "Bearer nope"})
        assert r.status_code == 401 and r.json() == {"detail": "bad token"}, path
        r = client.request(method, path, json=body, headers={"Authorization": f"Basic {TOKEN}"})
        assert r.status_code == 401, path
    time.sleep(0.3)
    kinds = {e["kind"] for e in client.get("/api/events", params={"limit": 1000}).json()}
    assert "request_sent" not in kinds            # nothing reached the team


@pytest.mark.parametrize(("body", "detail"), [
    ({"id": "T9", "skills": ["driving"]}, "POST /api/tasks: task.target: Field required"),
    ({"id": "T9", "skills": ["driving", "laser"], "target": [1, 2]},
     "POST /api/tasks: task.skills: unknown skill 'laser'"),
    ({"id": "T1", "skills": ["driving"], "target": [1, 2]},
     "POST /api/tasks: task.id: task 'T1' exists already"),
    ({"id": "T9", "skills": ["driving"], "target": [1, 2], "priority": "urgent"},
     "POST /api/tasks: task.priority: Input should be 'high', 'medium' or 'low'"),
    ({"id": "T9", "skills": ["driving"], "target": [1, 2], "release": "completed:T77"},
     "POST /api/tasks: task.release: names unknown task 'T77'"),
])
def test_a_bad_task_is_422_with_one_line_naming_the_field(
        sim: tuple[TestClient, SimulatedRun], body: dict[str, Any], detail: str) -> None:
    client, _ = sim
    r = client.post("/api/tasks", json=body, headers=AUTH)
    assert r.status_code == 422 and r.json() == {"detail": detail}
    assert "\n" not in r.json()["detail"]


def test_other_bad_requests_are_422(sim: tuple[TestClient, SimulatedRun]) -> None:
    client, _ = sim
    r = client.put("/api/tasks/T1/priority", json={"priority": "urgent"}, headers=AUTH)
    assert r.status_code == 422 and r.json()["detail"].startswith("priority: Input should be")
    r = client.post("/api/requests", json={"op": "cancel"}, headers=AUTH)
    assert r.status_code == 422 and r.json()["detail"].startswith(
        "POST /api/requests: op: 'cancel' is not a request")
    r = client.post("/api/tasks", content=b"{not json", headers=AUTH)
    assert r.status_code == 422 and r.json() == {"detail": "body: not JSON"}
    r = client.post("/api/tasks", json=[1, 2], headers=AUTH)
    assert r.status_code == 422


# --------------------------------------------------------------------------- requests


def test_an_added_task_is_taken_in_allocated_and_completed(
        sim: tuple[TestClient, SimulatedRun]) -> None:
    client, run = sim
    until(lambda: client.get("/api/processes").json())
    r = client.post("/api/tasks", json={"id": "T9", "skills": ["driving", "arm"],
                                        "target": [-20.0, -20.0], "priority": "high"},
                    headers=AUTH)
    assert r.status_code == 202, r.text
    doc = r.json()
    assert doc["accepted"] and doc["request"]["op"] == "add_task"
    assert doc["request"]["task"]["target"] == [-20.0, -20.0]
    t9 = until(lambda: client.get("/api/tasks/T9").status_code == 200 and task(client, "T9"))
    assert t9["priority"] == "high" and t9["skills"] == ["driving", "arm"]
    held = until(lambda: task(client, "T9")["holders"])
    assert set(held) <= {"R4", "R5", "R6"}        # the arm robots
    done = until(lambda: task(client, "T9")["status"] == "completed", timeout=60)
    assert done
    result = run.wait(60)
    assert "T9" in result.completed and result.success
    kinds = [e["kind"] for e in result.events]
    assert "request_sent" in kinds and "task_added" in kinds


def test_cancel_priority_and_service_requests_reach_the_robots(
        sim: tuple[TestClient, SimulatedRun]) -> None:
    client, _ = sim
    assert client.post("/api/tasks/T6/cancel", headers=AUTH).status_code == 202
    assert client.put("/api/tasks/T5/priority", json={"priority": "high"},
                      headers=AUTH).status_code == 202
    assert client.post("/api/robots/R5/out-of-service", headers=AUTH).status_code == 202
    until(lambda: task(client, "T6")["status"] == "cancelled")
    until(lambda: task(client, "T5")["priority"] == "high")
    until(lambda: client.get("/api/robots/R5").json()["status"] == "out of service")
    assert client.post("/api/robots/R5/in-service", headers=AUTH).status_code == 202
    until(lambda: client.get("/api/robots/R5").json()["status"] != "out of service")
    r = client.post("/api/requests", json={"op": "robot_out", "robot": "R6", "id": "out-6"},
                    headers=AUTH)
    assert r.status_code == 202 and r.json()["request"]["id"] == "out-6"
    until(lambda: client.get("/api/robots/R6").json()["status"] == "out of service")


# --------------------------------------------------------------------------- websocket


def test_websocket_sends_a_snapshot_then_numbered_deltas(sim: tuple[TestClient, SimulatedRun]
                                                         ) -> None:
    client, _ = sim
    with client.websocket_connect("/ws") as ws:
        first = json.loads(ws.receive_text())
        assert first["type"] == "snapshot" and first["seq"] == 0
        assert {r["id"] for r in first["robots"]} == {f"R{i}" for i in range(1, 7)}
        assert all("trail" in r for r in first["robots"])
        rev, moved = first["rev"], set()
        start = {r["id"]: (r["x"], r["y"]) for r in first["robots"]}
        for seq in range(1, 16):
            d = json.loads(ws.receive_text())
            assert d["type"] == "delta" and d["seq"] == seq and d["rev"] > rev
            assert d["sent_at"] <= time.time()
            rev = d["rev"]
            moved |= {r["id"] for r in d["robots"] if (r["x"], r["y"]) != start[r["id"]]}
        assert moved          # robots moved between messages


def test_the_mission_over_takes_no_requests(sim: tuple[TestClient, SimulatedRun]) -> None:
    client, run = sim
    run.stop()
    assert until(lambda: client.get("/api/state").json()["over"])
    assert client.get("/api/state").json()["verdict"] == "stopped"
    r = client.post("/api/robots/R1/out-of-service", headers=AUTH)
    assert r.status_code == 409 and r.json() == {"detail": "the mission is over"}


# --------------------------------------------------------------------------- replay


@pytest.fixture(scope="module")
def replay(tmp_path_factory: pytest.TempPathFactory) -> tuple[TestClient, Any]:
    result = run_mission(mission())
    folder = tmp_path_factory.mktemp("report")
    write_mcap(result, folder / "run.mcap")
    src = ReplaySource.from_report(folder)
    return TestClient(create_app(src, TOKEN), client=LOCAL), result


def test_replay_state_at_a_time_slider_position(replay: tuple[TestClient, Any]) -> None:
    client, result = replay
    at = 10.0
    state = client.get("/api/state", params={"t": at}).json()
    assert state["mode"] == "replay" and state["t"] == at
    assert state["mission"]["end_time"] == result.end_time
    where = {}
    for t, rid, x, y in result.trajectory:
        if t <= at:
            where[rid] = (x, y)
    assert {r["id"]: (r["x"], r["y"]) for r in state["robots"]} == where
    done = {t for t, times in result.completed.items() if times[0] <= at}
    assert {t["id"] for t in state["tasks"] if t["status"] == "completed"} == done
    back = client.get("/api/state", params={"t": 1.0}).json()     # and back again
    assert {t["id"] for t in back["tasks"] if t["status"] == "completed"} == {
        t for t, times in result.completed.items() if times[0] <= 1.0}
    end = client.get("/api/state").json()
    assert end["over"] and end["verdict"] == result.verdict
    assert client.get("/api/robots", params={"t": 0}).json()[0]["x"] == \
        result.mission.robots[0].position[0]


def test_a_replay_takes_no_requests(replay: tuple[TestClient, Any]) -> None:
    client, _ = replay
    r = client.post("/api/robots/R1/out-of-service", headers=AUTH)
    assert r.status_code == 409 and r.json() == {"detail": "a replayed report takes no requests"}
    assert client.post("/api/robots/R1/out-of-service").status_code == 401


def test_a_folder_without_a_recording_is_one_line(tmp_path: Path) -> None:
    from bnmrta.errors import InputError

    with pytest.raises(InputError, match=r"run.mcap: no recording here"):
        ReplaySource.from_report(tmp_path)
    (tmp_path / "run.mcap").write_bytes(b"not an mcap file")
    with pytest.raises(InputError, match=r"run.mcap: not a bnmrta recording"):
        ReplaySource.from_report(tmp_path)
