"""`bnmrta run SCENARIO [--report DIR] [--seed N]`: a mission in simulation, watched live.

Prints the events as they happen and, for every MRTA process, its rate table and allocation;
writes the report folder; appends the mission's attempts (evidence and outcome of every task a
robot took) as training records to the report's knowledge bases, where `bnmrta train` reads
them. Returns 0 when the mission succeeded and 1 when it failed; bad input raises
`bnmrta.errors.InputError` (the CLI turns it into one line and exit code 2).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from bnmrta.errors import InputError
from bnmrta.io.mission_file import load_mission
from bnmrta.mission_runner import MissionResult, run_mission

_SHOWN = {"task_released": "released", "task_started": "starts", "task_completed": "completed",
          "task_failed": "failed", "task_abandoned": "leaves", "robot_failure": "FAILED",
          "obstacle_sensed": "sensed an unknown obstacle", "obstacle_appeared": "obstacle appeared",
          "takeover": "backup took over", "auctioneer_elected": "elected auctioneer",
          "target_found": "found the target", "target_not_found": "found no target",
          "skill_degradation": "skill degraded", "node_crashed": "computer died"}


def attempts_to_records(result: MissionResult) -> dict[str, list[Any]]:
    """The mission's attempts as `bnmrta.learning.records.Record`s, per robot."""
    from bnmrta.learning.records import Record

    out: dict[str, list[Any]] = {}
    for a in result.attempts:
        ev = a["evidence"]
        d = ev.get("d")
        out.setdefault(str(a["robot"]), []).append(Record(
            task=str(a["task"]), a=int(ev.get("a", 0)), b=str(ev.get("b", "ST")), c=True,
            d=None if d is None else float(d), e=float(ev["e"]), h=bool(a["success"]),
            skills={str(k): bool(v) for k, v in ev.get("skills", {}).items()}))
    return out


def store_records(result: MissionResult, report_dir: Path) -> int:
    """Append the attempts to each robot's KB and to the fleet's ``records.sqlite``."""
    from bnmrta.learning.store import append_records

    per_robot = attempts_to_records(result)
    n = 0
    for rid, recs in per_robot.items():
        append_records(report_dir / "kb" / f"{rid}.sqlite", recs, source=result.mission.name)
        n += append_records(report_dir / "records.sqlite", recs, source=result.mission.name)
    return n


def event_printer(console: Console,
                  table_rows: int | None = None) -> Callable[[dict[str, Any]], None]:
    """Print a mission's events as they happen; an allocation with its rate table, or, with
    more bidders than `table_rows`, only its assignments (a 50-robot table costs the printing
    process a few hundred ms of CPU, which a live team on the same machine would feel)."""
    def show(ev: dict[str, Any]) -> None:
        kind = ev["kind"]
        t = float(ev.get("t", 0.0))
        if kind == "allocation":
            console.print(f"[bold]MRTA process {ev['process']}[/bold] at {t:.2f} s, "
                          f"auctioneer {ev['robot']} ({'; '.join(ev['reasons'])})")
            if table_rows is None or len(ev["robots"]) <= table_rows:
                console.print(_rate_table(ev))
            else:
                given = ", ".join(f"{tid} {'+'.join(rs)}"
                                  for tid, rs in sorted(ev["assignments"].items()))
                console.print(f"  {len(ev['robots'])} bidders, {len(ev['tasks'])} tasks: "
                              f"{given or 'nothing allocated'}", highlight=False, markup=False)
            return
        if kind not in _SHOWN:
            return
        who = ev.get("robot") or ""
        what = ev.get("task") or ev.get("of") or ""
        extra = ""
        if kind == "task_failed" or kind == "task_abandoned":
            extra = f" ({ev.get('reason')})"
        console.print(f"[dim]{t:8.2f}s[/dim] {who:>4} {_SHOWN[kind]} {what}{extra}",
                      highlight=False)
    return show


def _rate_table(ev: dict[str, Any]) -> Table:
    held = {r: t for t, rs in ev["assignments"].items() for r in rs}
    tab = Table()
    tab.add_column("robot")
    for t in ev["tasks"]:
        tab.add_column(t, justify="right")
    tab.add_column("takes")
    for rid, row in zip(ev["robots"], ev["rates"], strict=True):
        cells = [f"[bold green]{v:.6f}[/]" if held.get(rid) == t else f"{v:.6f}"
                 for t, v in zip(ev["tasks"], row, strict=True)]
        tab.add_row(rid, *cells, held.get(rid, "-"))
    return tab


def run_command(scenario_path: str | Path, report_dir: str | Path | None = None,
                seed: int | None = None, console: Console | None = None) -> int:
    """The `bnmrta run` command body: 0 success, 1 failure; InputError on bad input."""
    path = Path(scenario_path)
    if not path.exists():
        raise InputError(str(path), None, "no such mission file")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        mission = load_mission(path)
    if seed is not None and seed < 0:
        raise InputError("--seed", None, "must be a non-negative integer")
    out = console or Console(highlight=False)
    rep = Path(report_dir) if report_dir is not None else None
    out.print(f"[bold]{mission.name}[/bold]: {len(mission.robots)} robots, "
              f"{len(mission.tasks)} tasks, {mission.system.kind} MRS, tables {mission.cpts}")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        result = run_mission(mission, seed, on_event=event_printer(out),
                             kb_dir=None if rep is None else rep / "kb")
    verdict = "[bold green]mission succeeded[/]" if result.success else \
        "[bold red]mission failed[/]"
    out.print(f"{verdict}: {result.verdict} at {result.end_time:.2f} s "
              f"({len(result.processes)} MRTA processes, {result.wall_seconds:.2f} s wall)")
    if rep is not None:
        from bnmrta.report.files import write_report

        files = write_report(result, rep)
        n = store_records(result, rep)
        out.print(f"report: {files['summary']} ({n} training records in "
                  f"{rep / 'records.sqlite'})")
    return 0 if result.success else 1
