"""A live team on one machine: the world and every robot (and a router) as processes.

`start_team` starts them on loopback with a fresh team key and returns a `Team` that a test, a
benchmark or `launch` drives (kill -9 a robot, restart it, wait for the world) and whose
`close` leaves no process behind. The children are ordinary `bnmrta world|robot|router`
commands (`python -m bnmrta ...`).

Topologies: `mesh` (peer to peer: every process connects to the world's endpoint and zenoh
completes the mesh) or `router` (a zenoh router process first; every process a client of it).
A peer mesh of N processes keeps N(N-1)/2 links alive, each with its keep-alives, which on one
machine with dozens of processes takes most of a core; through a router each keeps one link.
The router only forwards frames: it needs no team key and cannot forge a message (they are
signed), though it sees them (use TLS where that matters); the team does not survive its death.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bnmrta.errors import InputError
from bnmrta.mission.node import remove_kb
from bnmrta.mission.session import load_live_mission, on_signals, transport
from bnmrta.runtime.wire import KEY_ENV, generate_team_key
from bnmrta.serve.auth import TOKEN_ENV

log = logging.getLogger("bnmrta.live")

TOPOLOGIES = ("mesh", "router")


def free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def spawn(args: list[str], env: dict[str, str], log_path: Path | None,
          stdout: int | None = None) -> subprocess.Popen[bytes]:
    """A `bnmrta` child process in its own session (so a kill reaches what it started)."""
    out: Any = stdout
    if log_path is not None:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        out = open(log_path, "ab")  # noqa: SIM115 - handed to the child, closed below
    try:
        return subprocess.Popen([sys.executable, "-m", "bnmrta", *args], env=env,
                                stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT if log_path is not None else None,
                                start_new_session=True)
    finally:
        if log_path is not None:
            out.close()


@dataclass
class Team:
    """The processes of a launched mission; `close` leaves none behind."""

    world: subprocess.Popen[bytes]
    robots: dict[str, subprocess.Popen[bytes]]
    endpoint: str
    env: dict[str, str]
    kb_dir: Path
    logs: Path
    mission_path: Path
    speed: float
    extra: list[subprocess.Popen[bytes]] = field(default_factory=list)
    #: the zenoh router every process goes through (topology "router"), else None (a mesh)
    router: subprocess.Popen[bytes] | None = None

    def all(self) -> list[subprocess.Popen[bytes]]:
        return [self.world, *self.robots.values(), *self.extra,
                *([self.router] if self.router is not None else [])]

    @property
    def mode(self) -> str:
        """The zenoh mode of the team's processes: `client` through a router, else `peer`."""
        return "peer" if self.router is None else "client"

    def start_robot(self, rid: str) -> subprocess.Popen[bytes]:
        """(Re)start robot `rid` (a restart rejoins from its knowledge base)."""
        p = spawn(["robot", "--mission", str(self.mission_path), "--id", rid,
                   "--connect", self.endpoint, "--kb", str(self.kb_dir / f"{rid}.sqlite"),
                   "--speed", str(self.speed), "--mode", self.mode],
                  self.env, self.logs / f"{rid}.log")
        self.robots[rid] = p
        return p

    def kill9(self, rid: str) -> None:
        p = self.robots[rid]
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=10)

    def close(self, grace: float = 10.0) -> None:
        """Wait `grace` s for the processes to exit, then SIGTERM, then SIGKILL."""
        deadline = time.monotonic() + grace
        for p in self.all():
            if p is self.router:
                continue  # it never ends by itself: the signals below stop it
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
        for sig in (signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.all() if p.poll() is None]
            if not alive:
                break
            for p in alive:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, sig)
            for p in alive:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.wait(timeout=5.0)
        for p in self.all():  # whatever a child started in its group goes too
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGKILL)


def _wait_listening(port: int, proc: subprocess.Popen[bytes], timeout: float) -> None:
    """Until something accepts TCP connections on the loopback `port` (the router `proc`)."""
    deadline = time.monotonic() + timeout
    while True:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            sock.settimeout(0.5)
            if sock.connect_ex(("127.0.0.1", port)) == 0:
                return
        if proc.poll() is not None:
            raise RuntimeError(f"the zenoh router exited with code {proc.returncode}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"the zenoh router did not listen on port {port} in {timeout:g} s")
        time.sleep(0.05)


def start_team(mission_path: str | Path, report: Path, *, speed: float = 1.0,
               timeout: float | None = None, world_log: Path | None = None,
               start_timeout: float = 120.0, topology: str = "mesh",
               console: tuple[str, int] | None = None, console_token: str | None = None,
               console_token_file: Path | None = None, console_linger: float = 0.0) -> Team:
    """Start the world and every robot on loopback with a fresh team key (module docstring).

    `console` (host, port): the world process serves the console there (`bnmrta world
    --serve`); its token is `console_token` (handed over in the environment), else read from
    `console_token_file`, else one the world generates and prints."""
    if topology not in TOPOLOGIES:
        raise InputError("--topology", None, f"{topology!r}: use mesh or router")
    mission = load_live_mission(mission_path)
    port = free_loopback_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items() if k != KEY_ENV}
    env[KEY_ENV] = generate_team_key()  # in the environment: not visible in `ps`
    env.pop(TOKEN_ENV, None)
    if console_token is not None:
        env[TOKEN_ENV] = console_token
    kb_dir = report / "kb"
    kb_dir.mkdir(parents=True, exist_ok=True)
    for r in mission.robots:
        remove_kb(kb_dir / f"{r.id}.sqlite")
    logs = report / "logs"
    router = None
    try:
        if topology == "router":
            router = spawn(["router", "--listen", endpoint], env, logs / "router.log")
            _wait_listening(port, router, timeout=30.0)  # a client's first connect must succeed
            wargs = ["world", "--mission", str(mission_path), "--connect", endpoint,
                     "--mode", "client"]
        else:
            wargs = ["world", "--mission", str(mission_path), "--listen", endpoint]
        wargs += ["--report", str(report), "--report-in-place", "--speed", str(speed),
                  "--start-timeout", str(start_timeout)]
        if timeout is not None:
            wargs += ["--timeout", str(timeout)]
        if console is not None:
            wargs += ["--serve", "--host", console[0], "--port", str(console[1]),
                      "--linger", str(console_linger)]
            if console_token_file is not None:
                wargs += ["--token-file", str(console_token_file)]
        world = spawn(wargs, env, world_log)
    except BaseException:
        if router is not None:
            router.kill()
        raise
    team = Team(world=world, robots={}, endpoint=endpoint, env=env, kb_dir=kb_dir, logs=logs,
                mission_path=Path(mission_path), speed=speed, router=router)
    try:
        for r in mission.robots:
            team.start_robot(r.id)
    except BaseException:
        team.close(grace=0.0)
        raise
    return team


def launch(scenario: str | Path, report: str | Path | None = None, *,
           speed: float = 1.0, timeout: float | None = None, topology: str = "mesh",
           console: tuple[str, int] | None = None, console_token_file: Path | None = None,
           console_linger: float = 0.0) -> int:
    """The whole team as processes on loopback; the report as `bnmrta run` writes it.
    0 when the mission succeeded, 1 otherwise; no process is left behind either way.
    `console`: the world serves the console there (see `start_team`)."""
    mission = load_live_mission(scenario)
    tmp: tempfile.TemporaryDirectory[str] | None = None
    if report is None:
        tmp = tempfile.TemporaryDirectory(prefix="bnmrta-launch-")
        rep = Path(tmp.name)
    else:
        rep = Path(report)
        rep.mkdir(parents=True, exist_ok=True)
    wall = timeout if timeout is not None else mission.world.time_limit / speed + 60.0
    team = start_team(scenario, rep, speed=speed, timeout=wall, topology=topology,
                      console=console, console_token_file=console_token_file,
                      console_linger=console_linger)
    try:
        try:
            code = team.world.wait(timeout=wall + 180.0 + console_linger)
        except subprocess.TimeoutExpired:
            log.error("launch: the world process did not finish; stopping the team")
            code = 1
        return 0 if code == 0 else 1
    finally:
        team.close()
        if tmp is not None:
            shutil.rmtree(tmp.name, ignore_errors=True)
            tmp.cleanup()


def run_router(listen: Sequence[str] | None = None, *,
               zenoh_config: str | Path | None = None, timeout: float | None = None) -> int:
    """A zenoh router for processes started with `--mode client`, until SIGTERM/SIGINT or
    `timeout` wall seconds."""
    import zenoh

    default = None if zenoh_config is not None else ["tcp/127.0.0.1:7447"]  # else the file's
    cfg = transport(listen or default, None, zenoh_config, "peer").to_zenoh()
    cfg.insert_json5("mode", '"router"')
    stop = threading.Event()
    on_signals(stop.set)
    session = zenoh.open(cfg)
    try:
        locators = json.loads(cfg.get_json("listen/endpoints"))
        print(f"router {session.info.zid()} listening on {', '.join(locators)}", flush=True)
        stop.wait(timeout)
    finally:
        with contextlib.suppress(Exception):
            session.close()  # type: ignore[no-untyped-call]  # the stub lacks "-> None"
    return 0
