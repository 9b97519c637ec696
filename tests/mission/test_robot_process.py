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
from tests.runtime.conftest import TEAM_KEY

from .conftest import MISSIONS

pytestmark = pytest.mark.timeout(60)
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
