"""`bnmrta serve`, and the `--serve` of `run`, `world` and `launch`: the console on a port.

`serve REPORT` replays a finished report; `serve --join --mission M --connect E` attaches to a
running live team (with the team key). `run M --serve --speed S` plays a simulation on the wall
clock for the page; `launch M --serve` (through the world process) serves the live team. The
server binds to 127.0.0.1 unless `--host` says otherwise, and prints its address and the token
that requests need (generated per run, or read from `--token-file`).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from rich.console import Console

from bnmrta.errors import InputError
from bnmrta.mission.session import on_signals
from bnmrta.serve.app import create_app
from bnmrta.serve.auth import load_token
from bnmrta.serve.replay import ReplaySource
from bnmrta.serve.server import DEFAULT_HOST, DEFAULT_PORT, ConsoleServer, check_port
from bnmrta.serve.source import Source


@dataclass(frozen=True)
class ServeOptions:
    """Where and how a console listens, from the command line."""

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    token_file: Path | None = None
    #: wall seconds to keep serving once the run is over (0: stop with it)
    linger: float = 0.0
    #: the token, once read or generated (`checked`)
    token: str | None = None

    def checked(self) -> ServeOptions:
        """The options validated, the token read (before any run starts: bad input first)."""
        check_port(self.port)
        if self.linger < 0:
            raise InputError("--linger", None, "must be >= 0 seconds")
        return replace(self, token=self.token or load_token(self.token_file))


def start_console(source: Source, opts: ServeOptions, out: Console) -> ConsoleServer:
    """Start the web server on `source` and print where it is and its token."""
    token = opts.token or load_token(opts.token_file)
    server = ConsoleServer(create_app(source, token), opts.host, opts.port).start()
    out.print(f"console ({source.mode}): {server.url}/#token={token}", markup=False,
              soft_wrap=True, highlight=False)
    if opts.token_file is None:
        out.print(f"console token: {token} (requests need 'Authorization: Bearer <token>')",
                  markup=False, soft_wrap=True, highlight=False)
    return server


def linger(server: ConsoleServer, seconds: float, out: Console) -> None:
    """Keep serving the final state for `seconds` (SIGINT/SIGTERM end it sooner)."""
    if seconds > 0:
        out.print(f"console: the run is over; serving it {seconds:g} s more "
                  f"(replay later with bnmrta serve REPORT)")
        stop = threading.Event()
        on_signals(stop.set)
        stop.wait(seconds)
    server.stop()


def serve_command(report: Path | None, opts: ServeOptions, *, join: bool = False,
                  mission: Path | None = None, connect: Sequence[str] | None = None,
                  listen: Sequence[str] | None = None, key_file: Path | None = None,
                  zenoh_config: Path | None = None, mode: str | None = None,
                  timeout: float | None = None, console: Console | None = None) -> int:
    """`bnmrta serve`: 0 when it ended normally; InputError on bad input."""
    out = console or Console(highlight=False)
    opts = opts.checked()
    if join == (report is not None):
        raise InputError("bnmrta serve", None, "give a report folder to replay, or --join "
                                               "--mission M --connect E to attach to a team")
    if report is not None:
        return _serve_until_signal(ReplaySource.from_report(report), opts, out, timeout)
    if mission is None:
        raise InputError("--mission", None, "--join needs the team's mission file")
    from bnmrta.serve.join import JoinedTeam

    team = JoinedTeam(mission, connect=connect, listen=listen, key_file=key_file,
                      zenoh_config=zenoh_config, mode=mode)
    team.start()
    try:
        if not team.synced.wait(15.0):
            out.print("console: no answer from the team's world yet; still asking")
        return _serve_until_signal(team.source, opts, out, timeout, ended=team.ended)
    finally:
        team.close()


def _serve_until_signal(source: Source, opts: ServeOptions, out: Console,
                        timeout: float | None, ended: threading.Event | None = None) -> int:
    server = start_console(source, opts, out)
    stop = threading.Event()
    on_signals(stop.set)
    deadline = None if timeout is None else time.monotonic() + timeout
    try:
        while not stop.wait(0.2):
            if deadline is not None and time.monotonic() > deadline:
                break
            if ended is not None and ended.is_set():
                out.print("console: the team's mission is over")
                with contextlib.suppress(Exception):
                    linger(server, opts.linger, out)
                return 0
    finally:
        server.stop()
    return 0
