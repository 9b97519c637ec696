"""`bnmrta serve`, `bnmrta run --serve`: bad input is one line and exit 2; a served run plays
on the wall clock, prints the console's address and token, and writes the same report."""

from __future__ import annotations

import io
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
from rich.console import Console

from bnmrta.cli.run import run_command
from bnmrta.cli.serve import ServeOptions, serve_command
from bnmrta.errors import InputError
from bnmrta.mission.team import free_loopback_port
from tests.mission.conftest import MISSIONS

pytestmark = pytest.mark.timeout(120)


def bnmrta(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "bnmrta", *args], capture_output=True,
                          text=True, timeout=60)


@pytest.mark.parametrize(("args", "line"), [
    (["serve"], "error: bnmrta serve: give a report folder to replay, or --join"),
    (["serve", "/nonexistent/report"], "error: /nonexistent/report/run.mcap: no recording"),
    (["serve", "--join"], "error: --mission: --join needs the team's mission file"),
    (["serve", "x", "--port", "99999"], "error: --port: 99999: use 0 (any free port) to 65535"),
    (["run", "missions/ch8_distributed.yaml", "--serve", "--speed", "0"],
     "error: --speed: must be > 0"),
    (["serve", "x", "--token-file", "/nonexistent/token"],
     "error: /nonexistent/token: cannot read the token file"),
])
def test_bad_input_is_one_line_and_exit_2(args: list[str], line: str) -> None:
    p = bnmrta(*args)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().startswith(line), p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_a_short_token_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "token").write_text("short\n")
    (tmp_path / "token").chmod(0o600)
    with pytest.raises(InputError, match="at least 16 characters"):
        serve_command(tmp_path, ServeOptions(port=0, token_file=tmp_path / "token"))


def test_run_serve_plays_on_the_wall_clock_and_writes_the_report(tmp_path: Path) -> None:
    buf = io.StringIO()
    port = free_loopback_port()
    seen: list[dict[str, object]] = []

    def poll() -> None:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not seen:
            try:
                seen.append(httpx.get(f"http://127.0.0.1:{port}/api/state", timeout=2).json())
            except httpx.HTTPError:
                time.sleep(0.05)
    watcher = threading.Thread(target=poll)
    watcher.start()
    t0 = time.monotonic()
    code = run_command(MISSIONS / "ch8_distributed.yaml", tmp_path / "rep", 0,
                       console=Console(file=buf, width=200),
                       serve=ServeOptions(port=port), speed=10.0)
    wall = time.monotonic() - t0
    watcher.join()
    assert code == 0
    text = buf.getvalue()
    m = re.search(rf"console \(simulation\): http://127\.0\.0\.1:{port}/#token=(\S+)", text)
    assert m and f"console token: {m.group(1)}" in text
    assert wall >= 22.2 / 10.0                 # 22.2 mission seconds at 10x
    assert seen and seen[0]["mode"] == "simulation"
    for name in ("summary.md", "run.mcap", "replay.gif", "timeline.json"):
        assert (tmp_path / "rep" / name).exists(), name
    with pytest.raises(httpx.HTTPError):     # the console stopped with the run
        httpx.get(f"http://127.0.0.1:{port}/api/state", timeout=2)
