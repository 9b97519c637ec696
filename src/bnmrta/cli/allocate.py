"""`bnmrta allocate MISSION [--rates FILE] [--solver NAME] [--json]`.

Without `--rates` the success rates come from the mission's task networks for the tasks released
at the start; with it, from a CSV laid out like the thesis tables, whose columns name the offered
tasks (any of the mission's, e.g. tasks in progress offered again).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from bnmrta.allocation import SOLVERS
from bnmrta.allocation.problem import AllocationProblem, FloatMatrix
from bnmrta.allocation.result import Allocation
from bnmrta.core.domain import Mission
from bnmrta.errors import InputError


def allocate_command(mission_path: str | Path, rates_path: str | Path | None, solver: str,
                     as_json: bool, *, console: Console | None = None) -> int:
    """Allocate and print; bad input raises `InputError` (the CLI makes it exit code 2)."""
    from bnmrta.io.mission_file import load_mission

    if solver not in SOLVERS:
        raise InputError("--solver", None, f"unknown solver {solver!r}; choose one of "
                         f"{', '.join(SOLVERS)}")
    mission = load_mission(mission_path)
    if rates_path is not None:
        robot_ids, task_ids, rates = _read_rates(Path(rates_path))
        source = str(rates_path)
    else:
        robot_ids, task_ids, rates = _network_rates(mission)
        source = str(mission_path)
    known_tasks = {t.id for t in mission.tasks}
    for tid in task_ids:
        if tid not in known_tasks:
            raise InputError(source, tid, f"task {tid!r} is not in the mission")
    known_robots = {r.id for r in mission.robots}
    for rid in robot_ids:
        if rid not in known_robots:
            raise InputError(source, rid, f"robot {rid!r} is not in the mission")
    try:
        problem = AllocationProblem.from_mission(mission, [mission.task(t) for t in task_ids],
                                                 rates, robot_ids)
        result = SOLVERS[solver](problem, seed=0)
    except ValueError as e:
        raise InputError(source, None, str(e)) from None
    con = console or Console(highlight=False)
    if as_json:
        con.print_json(json.dumps(result.to_json_dict()))
    else:
        con.print(render_table(problem, result))
        for line in describe(problem, result):
            con.print(line, markup=False)
    return 0


def _read_rates(path: Path) -> tuple[tuple[str, ...], tuple[str, ...], FloatMatrix]:
    from bnmrta.io.rates_file import read_rates_file

    return read_rates_file(path)  # UTF-8, bounded, ASCII numbers: any problem an InputError


def _network_rates(mission: Mission) -> tuple[tuple[str, ...], tuple[str, ...], FloatMatrix]:
    """The rates engine's table for the tasks released at the start."""
    from bnmrta import rates as rates_engine

    table = rates_engine.mission_rates(mission)
    return (tuple(table.robots), tuple(table.tasks),
            np.asarray(table.rates, dtype=np.float64))


def render_table(problem: AllocationProblem, result: Allocation) -> Table:
    """The rate table as the thesis prints it, chosen rates marked with *."""
    table = Table(title=f"Success rates and allocation ({result.solver})")
    table.add_column("")
    for tid in problem.tasks:
        table.add_column(_label(tid, "Task"), justify="right")
    for r, rid in enumerate(problem.robots):
        cells = []
        for t in range(problem.n_tasks):
            mark = "*" if r in result.teams.get(t, ()) else " "
            cells.append(f"{problem.rates[r, t]:.6f}{mark}")
        table.add_row(_label(rid, "Robot"), *cells)
    return table


def describe(problem: AllocationProblem, result: Allocation) -> Sequence[str]:
    """One line per task and a summary with the certificate."""
    lines = []
    for t, tid in enumerate(problem.tasks):
        team = result.assignments.get(tid)
        who = " and ".join(_label(r, "Robot") for r in team) if team else "unallocated"
        if not team and not problem.staffable[t]:
            who += f" (cannot be staffed: {_why_unstaffable(problem, t)})"
        lines.append(f"{_label(tid, 'Task')}: {who}")
    if result.unassigned_robots:
        lines.append("Idle: " + ", ".join(_label(r, "Robot") for r in result.unassigned_robots))
    proof = "proven optimal" if result.optimal else "not proven optimal"
    if not result.optimal and result.gap is not None:
        proof += f" (Eq. 6.8 gap <= {result.gap:.6g})"
    lines.append(f"Eq. 6.8 = {result.objective:.6f}; {result.tasks_allocated} tasks, "
                 f"{result.robots_assigned} robots; {proof}; {result.status}; "
                 f"{result.seconds * 1000:.1f} ms")
    return lines


def _why_unstaffable(problem: AllocationProblem, t: int) -> str:
    need, fixed = problem.team_size[t], problem.fixed_team[t]
    if fixed is not None and not fixed:
        return "its all: team has no working robot"
    able = int(problem.eligible[:, t].sum())
    return f"needs {need} robot{'s' if need != 1 else ''}, {able} above the threshold"


def _label(ident: str, word: str) -> str:
    """R3 -> Robot 3, T5 -> Task 5, as the thesis names them; other ids unchanged."""
    if len(ident) > 1 and ident[0] == word[0] and ident[1:].isdigit():
        return f"{word} {ident[1:]}"
    return ident
