"""`bnmrta run SCENARIO [--report DIR] [--seed N] [--serve --speed S]`: a mission in
simulation, watched live (with `--serve`, also in the console: played on the wall clock).

Prints the events as they happen and, for every MRTA process, its rate table and allocation;
writes the report folder; appends the mission's attempts (evidence and outcome of every task a
robot took) as training records to the report's knowledge bases, where `bnmrta train` reads
them. Returns 0 when the mission succeeded and 1 when it failed; bad input raises
`bnmrta.errors.InputError` (the CLI turns it into one line and exit code 2).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console

from bnmrta.cli.console import event_printer
from bnmrta.core.domain import Mission
from bnmrta.errors import InputError
from bnmrta.io.mission_file import load_mission
from bnmrta.mission.records import store_records
from bnmrta.mission.result import MissionResult
from bnmrta.mission.simulate import run_mission
from bnmrta.report.files import write_report

if TYPE_CHECKING:
    from bnmrta.cli.serve import ServeOptions


def print_verdict(out: Console, result: MissionResult) -> None:
    verdict = "[bold green]mission succeeded[/]" if result.success else \
        "[bold red]mission failed[/]"
    out.print(f"{verdict}: {result.verdict} at {result.end_time:.2f} s "
              f"({len(result.processes)} MRTA processes, {result.wall_seconds:.2f} s wall)")


def finish_report(out: Console, result: MissionResult, report_dir: Path) -> None:
    """Write the report folder and append the mission's training records."""
    files = write_report(result, report_dir)
    n = store_records(result, report_dir)
    out.print(f"report: {files['summary']} ({n} training records in "
              f"{report_dir / 'records.sqlite'})")


def run_command(scenario_path: str | Path, report_dir: str | Path | None = None,
                seed: int | None = None, console: Console | None = None,
                serve: ServeOptions | None = None, speed: float = 1.0) -> int:
    """The `bnmrta run` command body: 0 success, 1 failure; InputError on bad input. With
    `serve`, the run is played at `speed` simulated seconds per wall second for the console."""
    path = Path(scenario_path)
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
    rep = Path(report_dir) if report_dir is not None else None
    out.print(f"[bold]{mission.name}[/bold]: {len(mission.robots)} robots, "
              f"{len(mission.tasks)} tasks, {mission.system.kind} MRS, tables {mission.cpts}")
    kb = None if rep is None else rep / "kb"
    if serve is not None:
        return _served(mission, seed, kb, rep, out, serve, speed)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        result = run_mission(mission, seed, on_event=event_printer(out), kb_dir=kb)
    print_verdict(out, result)
    if rep is not None:
        finish_report(out, result, rep)
    return 0 if result.success else 1


def _served(mission: Mission, seed: int | None, kb: Path | None, rep: Path | None,
            out: Console, serve: ServeOptions, speed: float) -> int:
    """The run on the wall clock in a thread, the console in another, until it is over."""
    from bnmrta.cli.serve import linger, start_console  # the web stack only when served
    from bnmrta.serve.simulated import SimulatedRun

    run = SimulatedRun(mission, speed=speed, seed=seed, kb_dir=kb, on_event=event_printer(out))
    server = start_console(run.source, serve, out)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
            result = run.start().wait()
        print_verdict(out, result)
        if rep is not None:
            finish_report(out, result, rep)
        linger(server, serve.linger, out)
    finally:
        server.stop()
    return 0 if result.success else 1
