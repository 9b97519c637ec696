"""`bnmrta run SCENARIO [--report DIR [--overwrite]] [--seed N]`: a mission in simulation.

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
from pathlib import Path

from rich.console import Console

from bnmrta.cli.console import event_printer
from bnmrta.errors import InputError
from bnmrta.io.mission_file import load_mission
from bnmrta.mission.records import RECORDS_FILE, store_records
from bnmrta.mission.result import MissionResult
from bnmrta.mission.simulate import run_mission
from bnmrta.report.files import write_report
from bnmrta.report.folder import SUMMARY, check_report_destination, staged_report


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
                seed: int | None = None, console: Console | None = None, *,
                overwrite: bool = False) -> int:
    """The `bnmrta run` command body: 0 success, 1 failure; InputError on bad input."""
    path = Path(scenario_path)
    rep = Path(report_dir) if report_dir is not None else None
    if rep is not None:
        check_report_destination(rep, "--report", overwrite=overwrite)
    if not path.exists():
        raise InputError(str(path), None, "no such mission file")
    if seed is not None and seed < 0:
        raise InputError("--seed", None, "must be a non-negative integer")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        mission = load_mission(path)
    out = console or Console(highlight=False)
    out.print(f"[bold]{mission.name}[/bold]: {len(mission.robots)} robots, "
              f"{len(mission.tasks)} tasks, {mission.system.kind} MRS, tables {mission.cpts}")
    printer = event_printer(out)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        if rep is None:
            result = run_mission(mission, seed, on_event=printer)
            print_verdict(out, result)
            return 0 if result.success else 1
        with staged_report(rep, "--report", overwrite=overwrite) as stage:
            result = run_mission(mission, seed, on_event=printer, kb_dir=stage / "kb")
            print_verdict(out, result)
            n = write_run_report(result, stage)
    result.kb_dir = rep / "kb"
    print_report(out, rep, n)
    return 0 if result.success else 1
