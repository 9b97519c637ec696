"""`bnmrta run SCENARIO [--report DIR [--overwrite]] [--seed N] [--serve --speed S]`: a mission
in simulation, watched live (with `--serve`, also in the console: played on the wall clock).

Prints the events as they happen and, for every MRTA process, its rate table and allocation;
writes the report folder with the mission's attempts (evidence and outcome of every task a
robot took) as training records, in each robot's knowledge base and in `records.sqlite`, where
`bnmrta train` reads them. The report is built whole beside DIR and moved into place when
complete (`bnmrta.report.folder`): a failed, interrupted or killed run leaves DIR as it was;
a DIR that already holds a report is replaced only with `--overwrite`. Returns 0 when the
mission succeeded and 1 when it failed; bad input raises `bnmrta.errors.InputError` (the CLI
turns it into one line and exit code 2), before anything runs.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console

from bnmrta.cli.console import event_printer
from bnmrta.core.domain import Mission
from bnmrta.errors import InputError
from bnmrta.io.mission_file import load_mission
from bnmrta.mission.records import RECORDS_FILE, store_records
from bnmrta.mission.result import MissionResult
from bnmrta.mission.simulate import run_mission
from bnmrta.report.files import write_report
from bnmrta.report.folder import SUMMARY, check_report_destination, staged_report

if TYPE_CHECKING:
    from bnmrta.cli.serve import ServeOptions
    from bnmrta.serve.server import ConsoleServer

#: A run of the mission given the folder for its knowledge bases (None: a temporary one).
Simulate = Callable[[Path | None], MissionResult]


def print_verdict(out: Console, result: MissionResult) -> None:
    verdict = "[bold green]mission succeeded[/]" if result.success else \
        "[bold red]mission failed[/]"
    out.print(f"{verdict}: {result.verdict} at {result.end_time:.2f} s "
              f"({len(result.processes)} MRTA processes, {result.wall_seconds:.2f} s wall)")


def write_run_report(result: MissionResult, folder: Path) -> int:
    """The whole report of a run into `folder` (a staging folder): the training records, then
    the report's files, the summary last. Returns how many training records it holds."""
    n = store_records(result, folder)
    write_report(result, folder)
    return n


def print_report(out: Console, report_dir: Path, n: int) -> None:
    out.print(f"report: {report_dir / SUMMARY} ({n} training records in "
              f"{report_dir / RECORDS_FILE})")


def run_command(scenario_path: str | Path, report_dir: str | Path | None = None,
                seed: int | None = None, console: Console | None = None,
                serve: ServeOptions | None = None, speed: float = 1.0, *,
                overwrite: bool = False) -> int:
    """The `bnmrta run` command body: 0 success, 1 failure; InputError on bad input. With
    `serve`, the run is played at `speed` simulated seconds per wall second for the console."""
    path = Path(scenario_path)
    rep = Path(report_dir) if report_dir is not None else None
    if rep is not None:
        check_report_destination(rep, "--report", overwrite=overwrite)
    if not path.exists():
        raise InputError(str(path), None, "no such mission file")
    if seed is not None and seed < 0:
        raise InputError("--seed", None, "must be a non-negative integer")
    if not speed > 0:
        raise InputError("--speed", None, "must be > 0 (simulated seconds per wall second)")
    if serve is not None:
        serve = serve.checked()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        mission = load_mission(path)
    out = console or Console(highlight=False)
    out.print(f"[bold]{mission.name}[/bold]: {len(mission.robots)} robots, "
              f"{len(mission.tasks)} tasks, {mission.system.kind} MRS, tables {mission.cpts}")
    if serve is not None:
        return _served(mission, seed, rep, overwrite, out, serve, speed)

    def simulate(kb: Path | None) -> MissionResult:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
            return run_mission(mission, seed, on_event=event_printer(out), kb_dir=kb)
    result = simulate_and_report(simulate, rep, overwrite, out)
    return 0 if result.success else 1


def simulate_and_report(simulate: Simulate, rep: Path | None, overwrite: bool,
                        out: Console) -> MissionResult:
    """Run `simulate` (its KBs in the staged report), print the verdict, write the report and
    move it into place whole; without `rep`, only the run and the verdict."""
    if rep is None:
        result = simulate(None)
        print_verdict(out, result)
        return result
    with staged_report(rep, "--report", overwrite=overwrite) as stage:
        result = simulate(stage / "kb")
        print_verdict(out, result)
        n = write_run_report(result, stage)
    result.kb_dir = rep / "kb"
    print_report(out, rep, n)
    return result


def _served(mission: Mission, seed: int | None, rep: Path | None, overwrite: bool,
            out: Console, serve: ServeOptions, speed: float) -> int:
    """The run on the wall clock in a thread, the console in another, until it is over."""
    from bnmrta.cli.serve import linger, start_console  # the web stack only when served
    from bnmrta.serve.simulated import SimulatedRun

    servers: list[ConsoleServer] = []

    def simulate(kb: Path | None) -> MissionResult:
        run = SimulatedRun(mission, speed=speed, seed=seed, kb_dir=kb,
                           on_event=event_printer(out))
        servers.append(start_console(run.source, serve, out))
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
            return run.start().wait()
    try:
        result = simulate_and_report(simulate, rep, overwrite, out)
        linger(servers[0], serve.linger, out)
    finally:
        for server in servers:
            server.stop()
    return 0 if result.success else 1
