"""`bnmrta network MISSION --task T --robot R --format F --out FILE [--cpts SET]`: one task's
network for one robot, with its tables and evidence, exported (BIF, XMLBIF) or drawn (SVG, PNG).
"""

from __future__ import annotations

from pathlib import Path

from bnmrta.core.network import build_task_network, posterior_success
from bnmrta.errors import InputError
from bnmrta.io.export import FORMATS, UnnormalisedExportError, render
from bnmrta.io.files import write_atomic
from bnmrta.io.mission_file import load_mission
from bnmrta.io.outputs import check_output_file
from bnmrta.io.tables_file import mission_tables
from bnmrta.world.grid import mission_grid
from bnmrta.world.travel import travel_seconds


def network_command(mission_path: str | Path, task_id: str, robot_id: str, fmt: str,
                    out_path: str | Path, cpts: str | None = None, *,
                    summaries: bool = False) -> int:
    """`bnmrta network MISSION --task T --robot R --format F --out FILE [--cpts SET]`.

    `cpts` overrides the mission's table set; `summaries` adds CPT summaries to a drawing.
    Bad input raises `InputError`; returns the exit code (0).
    """
    source = str(mission_path)
    check_output_file(out_path, "--out")
    if fmt not in FORMATS:
        raise InputError(source, "format", f"unknown format {fmt!r} (one of "
                                           f"{', '.join(FORMATS)})")
    mission = load_mission(mission_path)
    try:
        task = mission.task(task_id)
    except KeyError:
        known = ", ".join(t.id for t in mission.tasks)
        raise InputError(source, "task", f"no task {task_id!r} (tasks: {known})") from None
    try:
        robot = mission.robot(robot_id)
    except KeyError:
        known = ", ".join(r.id for r in mission.robots)
        raise InputError(source, "robot", f"no robot {robot_id!r} (robots: {known})") from None
    tables = mission_tables(mission, cpts)
    cost = float(travel_seconds(mission, mission_grid(mission), [robot], [task])[0, 0])
    net = build_task_network(task, robot, tables, mission.robots, cost)
    try:
        data = render(net, fmt, summaries)
    except UnnormalisedExportError as e:
        raise InputError(source, "cpts", str(e)) from None
    try:
        write_atomic(out_path, data)
    except OSError as e:
        raise InputError(str(out_path), None, f"cannot write: {e.strerror or e}") from None
    print(f"wrote {out_path}: task {task.id}, robot {robot.id}, {len(net.nodes)} nodes, "
          f"success rate {posterior_success(net):.6f}")
    return 0
