"""Helpers for tests that start real processes: free loopback ports, child processes whose
output is read on threads (so no read blocks), and a fixture that kills every child."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from bnmrta.runtime.wire import KEY_ENV

NODE = Path(__file__).resolve().parent / "node.py"
TEAM_KEY = "test-team-key-" + "0123456789abcdef" * 2


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Child:
    """A child process; its stdout JSON lines and stderr lines collected by reader threads."""

    def __init__(self, args: list[str], env: dict[str, str]) -> None:
        self.args = args
        self.proc = subprocess.Popen(
            [sys.executable, str(NODE), *args],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
            start_new_session=True,  # its own process group, killed as a whole
            text=True,
        )
        self.events: queue.Queue[dict[str, Any]] = queue.Queue()
        self.seen: list[dict[str, Any]] = []
        self.stderr: list[str] = []
        threading.Thread(target=self._read_out, daemon=True).start()
        threading.Thread(target=self._read_err, daemon=True).start()

    def _read_out(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                self.events.put(json.loads(line))
            except ValueError:
                self.stderr.append("stdout: " + line)

    def _read_err(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr.append(line.rstrip("\n"))

    def expect(self, pred: Callable[[dict[str, Any]], bool], timeout: float,
               what: str = "event") -> dict[str, Any]:
        """The first event (seen before or arriving within `timeout` s) matching `pred`."""
        for ev in self.seen:
            if pred(ev):
                return ev
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(
                    f"no {what} from {self.args[:3]} within {timeout} s; "
                    f"events {self.seen[-10:]}; stderr {self.stderr[-10:]}"
                )
            try:
                ev = self.events.get(timeout=min(left, 0.2))
            except queue.Empty:
                continue
            self.seen.append(ev)
            if pred(ev):
                return ev

    def drain(self) -> list[dict[str, Any]]:
        """Every event so far."""
        while True:
            try:
                self.seen.append(self.events.get_nowait())
            except queue.Empty:
                return self.seen

    def wait_stderr(self, text: str, timeout: float) -> str:
        """The first stderr line containing `text`, waiting up to `timeout` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.stderr):
                if text in line:
                    return line
            time.sleep(0.05)
        raise AssertionError(f"no stderr line with {text!r}; got {self.stderr[-20:]}")

    def kill9(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)

    def terminate(self, timeout: float = 10.0) -> int:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill9()
            return -9


class Spawner:
    """Starts children with the team key (or not) and kills them all at the end."""

    def __init__(self) -> None:
        self.children: list[Child] = []

    def start(self, *args: str, key: str | None = TEAM_KEY) -> Child:
        env = {k: v for k, v in os.environ.items() if k != KEY_ENV}
        if key is not None:
            env[KEY_ENV] = key
        child = Child(list(args), env)
        self.children.append(child)
        return child

    def close(self) -> None:
        for c in self.children:
            if c.proc.poll() is None:
                c.kill9()


@pytest.fixture
def spawn() -> Iterator[Spawner]:
    s = Spawner()
    try:
        yield s
    finally:
        s.close()


@pytest.fixture
def team_key(monkeypatch: pytest.MonkeyPatch) -> bytes:
    monkeypatch.setenv(KEY_ENV, TEAM_KEY)
    return TEAM_KEY.encode()
