"""`bnmrta robot`, `world`, `router`, `launch`: a mission as live processes over zenoh.

Thin bodies over `bnmrta.mission` (robot_process, world_process, team): they set up logging,
print to the terminal and write the report; the mission layer does the rest. A report goes
where `bnmrta run` puts one, the same way (`bnmrta.report.folder`): its destination checked
before anything starts, the whole folder staged beside it and moved into place when complete.
`launch` stages the team's folder (knowledge bases, logs) and its world writes into it in
place (`--report-in-place`); a launch whose world wrote no report leaves the destination as
it was.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console

from bnmrta.cli.console import WORLD_TABLE_ROWS, DeferredPrinter, event_printer
from bnmrta.cli.run import print_report, print_verdict, write_run_report
from bnmrta.core.domain import Mission
from bnmrta.errors import InputError
from bnmrta.io.outputs import check_output_file
from bnmrta.mission.robot_process import HardwareFactory, run_robot
from bnmrta.mission.team import launch, run_router
from bnmrta.mission.world_process import WorldOutcome, WorldProcess, run_world, write_live_summary
from bnmrta.report.folder import (
    SUMMARY,
    IncompleteReport,
    check_report_destination,
    staged_report,
)

if TYPE_CHECKING:     # the web stack is imported only by a world that serves
    from bnmrta.cli.serve import ServeOptions
    from bnmrta.serve.live import WorldConsole
    from bnmrta.serve.server import ConsoleServer


def log_to_stderr() -> None:
    """A live process logs what it does, one line each, on stderr (a launched child's log)."""
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")


def robot_command(mission_path: str | Path, robot_id: str, *,
                  connect: Sequence[str] | None = None, listen: Sequence[str] | None = None,
                  kb: str | Path | None = None, key_file: str | Path | None = None,
                  zenoh_config: str | Path | None = None, speed: float = 1.0,
                  start_timeout: float = 120.0, timeout: float | None = None,
                  fresh: bool = False, hardware: HardwareFactory | None = None,
                  mode: str | None = None) -> int:
    """`bnmrta robot`: 0 when the mission ended, 1 otherwise; InputError on bad input."""
    if kb is not None:
        check_output_file(kb, "--kb")
    log_to_stderr()
    return run_robot(mission_path, robot_id, connect=connect, listen=listen, kb=kb,
                     key_file=key_file, zenoh_config=zenoh_config, speed=speed,
                     start_timeout=start_timeout, timeout=timeout, fresh=fresh,
                     hardware=hardware, mode=mode)


def world_command(mission_path: str | Path, *, listen: Sequence[str] | None = None,
                  connect: Sequence[str] | None = None, key_file: str | Path | None = None,
                  zenoh_config: str | Path | None = None, report: str | Path | None = None,
                  seed: int | None = None, speed: float = 1.0, start_timeout: float = 120.0,
                  timeout: float | None = None, quiet: bool = False,
                  mode: str | None = None, serve: ServeOptions | None = None,
                  overwrite: bool = False, report_in_place: bool = False) -> int:
    """`bnmrta world`: serve the world, watch the mission, write the report. 0 when the
    mission succeeded, 1 when it failed or timed out; InputError on bad input. With `serve`,
    the console of the live team too (`bnmrta.serve.live`).

    `report_in_place`: `report` is a folder a launcher staged (`launch`), written as it is."""
    rep = None if report is None else Path(report)
    if rep is not None and not report_in_place:
        check_report_destination(rep, "--report", overwrite=overwrite)
    if rep is not None and report_in_place and (rep / SUMMARY).exists():
        raise InputError(str(rep), "--report-in-place", "already holds a report")
    log_to_stderr()
    if serve is not None:
        serve = serve.checked()
    out = Console(highlight=False, quiet=quiet)
    servers: list[ConsoleServer] = []

    def attach(console: WorldConsole) -> None:
        if serve is not None:
            from bnmrta.cli.serve import start_console

            servers.append(start_console(console.source, serve, Console(highlight=False)))
    # no printer when quiet (rich would still render); big rate tables as assignments only
    printer = None if quiet else DeferredPrinter(
        event_printer(out, table_rows=WORLD_TABLE_ROWS))

    def header(mission: Mission, wp: WorldProcess) -> None:
        out.print(f"[bold]{mission.name}[/bold]: {len(mission.robots)} robots, "
                  f"{len(mission.tasks)} tasks, {mission.system.kind} MRS, live "
                  f"(speed {speed:g}); waiting for {', '.join(wp.robots)}")
    try:
        outcome = run_world(mission_path, listen=listen, connect=connect, key_file=key_file,
                            zenoh_config=zenoh_config, seed=seed, speed=speed,
                            start_timeout=start_timeout, timeout=timeout, mode=mode,
                            on_event=printer, on_begin=header, serve=serve is not None,
                            on_console=attach)
        result = outcome.result
        print_verdict(out, result)
        if rep is not None:
            if report_in_place:
                n = _write_live_report(outcome, rep)
            else:
                with staged_report(rep, "--report", overwrite=overwrite) as stage:
                    n = _write_live_report(outcome, stage)
            print_report(out, rep, n)
        if servers and serve is not None:
            from bnmrta.cli.serve import linger

            for server in servers:
                linger(server, serve.linger, out)
    finally:
        if printer is not None:
            printer.close()
        for server in servers:
            server.stop()
    return 0 if result.success else 1


def _write_live_report(outcome: WorldOutcome, folder: Path) -> int:
    """`live.json` and the report of `bnmrta run`, its summary last."""
    write_live_summary(outcome, folder / "live.json")
    return write_run_report(outcome.result, folder)


def router_command(listen: Sequence[str] | None = None, *,
                   zenoh_config: str | Path | None = None, timeout: float | None = None) -> int:
    """`bnmrta router`: a zenoh router until SIGTERM/SIGINT or `timeout` wall seconds."""
    return run_router(listen, zenoh_config=zenoh_config, timeout=timeout)


def launch_command(scenario: str | Path, report: str | Path | None = None, *,
                   speed: float = 1.0, timeout: float | None = None,
                   topology: str = "mesh", serve: ServeOptions | None = None,
                   overwrite: bool = False) -> int:
    """`bnmrta launch`: the whole team as processes on loopback (`bnmrta.mission.team`); with
    `serve`, the world process serves the console (its address and token on the terminal).
    0 when the mission succeeded, 1 otherwise (the report then left as it was when the world
    wrote none); InputError on bad input, before any process starts."""
    if report is not None:
        check_report_destination(report, "--report", overwrite=overwrite)
    log_to_stderr()
    if serve is not None:
        serve.checked()

    def run(folder: Path | None) -> int:
        return launch(scenario, folder, speed=speed, timeout=timeout, topology=topology,
                      console=None if serve is None else (serve.host, serve.port),
                      console_token_file=None if serve is None else serve.token_file,
                      console_linger=0.0 if serve is None else serve.linger)
    if report is None:
        return run(None)
    try:
        with staged_report(Path(report), "--report", overwrite=overwrite) as stage:
            code = run(stage)
    except IncompleteReport as e:
        Console(stderr=True, highlight=False).print(f"error: {e}", markup=False,
                                                    soft_wrap=True)
        return 1
    return code
