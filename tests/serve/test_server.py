"""The console on a real uvicorn bound to 127.0.0.1, reached with httpx and a websocket client:
loopback by default, a free port with 0, a taken port is one line, the token over HTTP."""

from __future__ import annotations

import json
import socket
import warnings
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from websockets.sync.client import connect

from bnmrta.errors import InputError
from bnmrta.io.mission_file import load_mission
from bnmrta.mission.simulate import run_mission
from bnmrta.report.mcap import write_mcap
from bnmrta.serve.app import create_app
from bnmrta.serve.replay import ReplaySource
from bnmrta.serve.server import DEFAULT_HOST, ConsoleServer
from tests.conftest import MISSIONS

TOKEN = "server-test-token-0123456789"
pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> ReplaySource:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = run_mission(load_mission(MISSIONS / "ch8_distributed.yaml"))
    folder = tmp_path_factory.mktemp("report")
    write_mcap(result, folder / "run.mcap")
    return ReplaySource.from_report(folder)


@pytest.fixture
def server(source: ReplaySource) -> Iterator[ConsoleServer]:
    srv = ConsoleServer(create_app(source, TOKEN), port=0).start()
    try:
        yield srv
    finally:
        srv.stop()


def test_listens_on_loopback_on_a_free_port(server: ConsoleServer) -> None:
    assert DEFAULT_HOST == "127.0.0.1" and server.host == "127.0.0.1" and server.port > 0
    assert server.url == f"http://127.0.0.1:{server.port}"
    r = httpx.get(f"{server.url}/api/state", timeout=10)
    assert r.status_code == 200 and r.json()["mission"]["name"] == "ch8-distributed"
    r = httpx.post(f"{server.url}/api/robots/R1/out-of-service", timeout=10)
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    r = httpx.post(f"{server.url}/api/robots/R1/out-of-service", timeout=10,
                   headers={"Authorization": f"Bearer {TOKEN}"})
    assert r.status_code == 409          # a replay: authorised, but it takes no requests


def test_a_taken_port_is_one_line(server: ConsoleServer, source: ReplaySource) -> None:
    with pytest.raises(InputError, match=rf"^--port: cannot listen on 127.0.0.1:{server.port}"):
        ConsoleServer(create_app(source, TOKEN), port=server.port).start()
    with pytest.raises(InputError, match="--port: 70000"):
        ConsoleServer(create_app(source, TOKEN), port=70000)


def test_not_reachable_on_other_addresses(server: ConsoleServer) -> None:
    """Bound to 127.0.0.1 only: the machine's other loopback addresses get no answer."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(2)
        assert s.connect_ex(("127.0.0.2", server.port)) != 0


def test_websocket_over_uvicorn(server: ConsoleServer) -> None:
    with connect(f"ws://127.0.0.1:{server.port}/ws", open_timeout=10) as ws:
        snap = json.loads(ws.recv(timeout=10))
    assert snap["type"] == "snapshot" and snap["mode"] == "replay"
    assert len(snap["robots"]) == 6


def test_package_assets_are_served(server: ConsoleServer, tmp_path: Path) -> None:
    for path, kind in [("/", "text/html"), ("/static/app.js", "javascript"),
                       ("/static/style.css", "text/css"), ("/docs", "text/html")]:
        r = httpx.get(server.url + path, timeout=10)
        assert r.status_code == 200 and kind in r.headers["content-type"], path
    page = httpx.get(server.url + "/", timeout=10).text
    assert "http://" not in page and "https://" not in page      # nothing from elsewhere
