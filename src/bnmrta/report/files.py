"""A mission's report folder: timeline (JSON, CSV), paths over the map, Gantt chart, summary.

Everything is drawn from a `MissionResult`, with matplotlib's Agg backend (no display needed):

- ``timeline.json`` / ``timeline.csv``: every event of agents and world, in time order;
- ``processes.json``: each MRTA process with its rate table and allocation;
- ``paths.png``: the robots' true paths over the map with its obstacles (Figs. 8.4, 9.6);
- ``gantt.png``: which robot worked on which task when;
- ``run.mcap``: the run as a recording with Foxglove's schemas (`bnmrta.report.mcap`);
- ``replay.gif``: the paths in motion (`bnmrta.report.animation`);
- ``summary.md``: the verdict, the MRTA processes with their rate tables, links to the rest.

Each file is written atomically (`bnmrta.io.files.write_atomic`), the summary last; a run
writes them into a staging folder that is moved into place whole (`bnmrta.report.folder`).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from bnmrta.io.files import write_atomic
from bnmrta.report.folder import SUMMARY

if TYPE_CHECKING:
    from bnmrta.mission.result import MissionResult

_COLORS = [f"C{i}" for i in range(10)]


def write_report(result: MissionResult, out: Path) -> dict[str, Path]:
    """Write the report's files into `out`, each atomically, the summary last; returns the
    files by role."""
    out.mkdir(parents=True, exist_ok=True)
    files = {"timeline_json": out / "timeline.json", "timeline_csv": out / "timeline.csv",
             "processes": out / "processes.json", "paths": out / "paths.png",
             "gantt": out / "gantt.png", "mcap": out / "run.mcap",
             "replay": out / "replay.gif", "summary": out / SUMMARY}
    write_timeline(result, files["timeline_json"], files["timeline_csv"])
    from bnmrta.report.animation import write_animation  # only where reports are written
    from bnmrta.report.mcap import write_mcap

    write_mcap(result, files["mcap"])
    write_animation(result, files["replay"])
    write_atomic(files["processes"], json.dumps([p.to_json_dict() for p in result.processes],
                                                indent=1) + "\n")
    plot_paths(result, files["paths"])
    plot_gantt(result, files["gantt"])
    write_atomic(files["summary"], summary_markdown(result, files))
    return files


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple | set):
        return [_jsonable(x) for x in v]
    if isinstance(v, float | int | str | bool) or v is None:
        return v
    return str(v)


def write_timeline(result: MissionResult, json_path: Path, csv_path: Path) -> None:
    events = [_jsonable(e) for e in result.events]
    write_atomic(json_path, json.dumps(events, indent=1) + "\n")
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(["t", "kind", "robot", "task", "details"])
    for e in events:
        details = {k: v for k, v in e.items() if k not in ("t", "kind", "robot", "task")}
        w.writerow([f"{float(e.get('t', 0.0)):.3f}", e["kind"], e.get("robot") or "",
                    e.get("task") or "", json.dumps(details, sort_keys=True)])
    write_atomic(csv_path, buf.getvalue())


def _save_figure(fig: Figure, path: Path) -> None:
    """A figure as a PNG, written atomically; the figure is closed."""
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=110)
    finally:
        plt.close(fig)
    write_atomic(path, buf.getvalue())


def robot_intervals(result: MissionResult) -> dict[str, list[tuple[str, float, float, str]]]:
    """Per robot: (task, start, end, how it ended) from the agents' events."""
    out: dict[str, list[tuple[str, float, float, str]]] = {}
    open_: dict[str, tuple[str, float]] = {}
    for e in result.events:
        k, rid = e["kind"], e.get("robot")
        if not isinstance(rid, str):
            continue
        if k == "task_started":
            open_[rid] = (str(e["task"]), float(e["t"]))
        elif k in ("robot_done", "task_abandoned", "task_failed") and rid in open_:
            tid, t0 = open_.pop(rid)
            how = {"robot_done": "done", "task_abandoned": "abandoned",
                   "task_failed": "failed"}[k]
            out.setdefault(rid, []).append((tid, t0, float(e["t"]), how))
    for rid, (tid, t0) in open_.items():
        out.setdefault(rid, []).append((tid, t0, result.end_time, "unfinished"))
    return out


def plot_paths(result: MissionResult, path: Path) -> None:
    m = result.mission
    fig, ax = plt.subplots(figsize=(7, 7))
    if m.map is not None:
        (x0, y0), (x1, y1) = m.map.bounds
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        for b in m.map.obstacles:
            ax.add_patch(Rectangle(b.min, b.max[0] - b.min[0], b.max[1] - b.min[1],
                                   color="0.35" if b.known else "tab:red", alpha=0.6))
    for f in m.faults:
        if f.obstacle is not None:
            b = f.obstacle
            ax.add_patch(Rectangle(b.min, b.max[0] - b.min[0], b.max[1] - b.min[1],
                                   color="tab:red", alpha=0.6, hatch="//"))
    for i, r in enumerate(m.robots):
        pts = [(x, y) for _, rid, x, y in result.trajectory if rid == r.id]
        if not pts:
            continue
        c = _COLORS[i % len(_COLORS)]
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "-", color=c, lw=1.8,
                label=r.id)
        ax.plot(*pts[0], "o", color=c, ms=7)
        ax.plot(*pts[-1], "s", color=c, ms=6)
    at: dict[tuple[float, float], list[str]] = {}
    for t in result.tasks:
        at.setdefault((float(t.target[0]), float(t.target[1])), []).append(t.id)
    for point, ids in at.items():
        ax.plot(*point, "*", color="black", ms=12)
        ax.annotate("/".join(ids), point, textcoords="offset points", xytext=(6, 4))
    for t in result.tasks:
        if t.deliver_to is not None and t.id in result.released:
            ax.annotate("", t.deliver_to, t.target,
                        arrowprops={"arrowstyle": "->", "color": "0.4", "ls": "--"})
    ax.set_aspect("equal")
    ax.set_xlabel("x (in)")
    ax.set_ylabel("y (in)")
    ax.set_title(f"{m.name}: robot paths (o start, s end, * task)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    _save_figure(fig, path)


def plot_gantt(result: MissionResult, path: Path) -> None:
    m = result.mission
    ivs = robot_intervals(result)
    tids = [t.id for t in result.tasks]
    fig, ax = plt.subplots(figsize=(9, 0.5 * len(m.robots) + 1.5))
    for row, r in enumerate(m.robots):
        for tid, t0, t1, how in ivs.get(r.id, []):
            c = _COLORS[tids.index(tid) % len(_COLORS)]
            ax.barh(row, max(t1 - t0, 0.05), left=t0, color=c,
                    alpha=1.0 if how == "done" else 0.45,
                    hatch=None if how == "done" else "//", edgecolor="black", lw=0.5)
            ax.text(t0 + (t1 - t0) / 2, row, tid, ha="center", va="center", fontsize=8)
    for p in result.processes:
        ax.axvline(p.t, color="0.6", lw=0.6, ls=":")
    ax.set_yticks(range(len(m.robots)), [r.id for r in m.robots])
    ax.invert_yaxis()
    ax.set_xlabel("mission time (s); dotted: MRTA processes; hatched: abandoned or failed")
    ax.set_title(f"{m.name}: tasks per robot")
    fig.tight_layout()
    _save_figure(fig, path)


def rate_table_markdown(result: MissionResult, index: int) -> str:
    p = result.processes[index]
    held = {r: t for t, rs in p.assignments.items() for r in rs}
    lines = ["| robot | " + " | ".join(p.tasks) + " | takes |",
             "|---|" + "---:|" * len(p.tasks) + "---|"]
    for i, rid in enumerate(p.robots):
        cells = []
        for j, t in enumerate(p.tasks):
            v = f"{p.rates[i][j]:.6f}"
            cells.append(f"**{v}**" if held.get(rid) == t else v)
        lines.append(f"| {rid} | " + " | ".join(cells) + f" | {held.get(rid, '-')} |")
    return "\n".join(lines)


def summary_markdown(result: MissionResult, files: dict[str, Path]) -> str:
    m = result.mission
    sysk = m.system
    setup = sysk.kind + (f", controller {sysk.controller}" if sysk.controller else "") + (
        ", teams " + "; ".join(f"{t}: {', '.join(rs)} (leader {sysk.leaders.get(t)})"
                               for t, rs in sysk.teams.items()) if sysk.teams else "")
    out = [f"# Mission {m.name}", "",
           f"- Verdict: **{'success' if result.success else 'failure'}** ({result.verdict})",
           f"- Set-up: {setup}; tables `{m.cpts}`; threshold {m.threshold}",
           f"- Seed {result.seed}; mission time {result.end_time:.2f} s; "
           f"{len(result.processes)} MRTA processes; wall {result.wall_seconds:.2f} s "
           f"({result.events_run} events)",
           f"- Network: {result.network['sent']} sent between robots, "
           f"{result.network['dropped']} dropped, {result.network['duplicated']} duplicated",
           "", "## Tasks", "", "| task | released (s) | completed (s) | by | found |",
           "|---|---:|---:|---|---|"]
    done_by = {e["task"]: e.get("team", [e.get("robot")]) for e in result.events
               if e["kind"] == "task_completed"}
    for t in result.tasks:
        rel = result.released.get(t.id)
        comp = result.completed.get(t.id)
        cancelled = result.cancelled.get(t.id)
        ended = f"{comp[0]:.2f}" if comp else (
            "" if cancelled is None else f"cancelled at {cancelled:.2f}")
        out.append(f"| {t.id}{' (added at run time)' if t.id in result.added else ''} | "
                   f"{'' if rel is None else f'{rel:.2f}'} | {ended} | "
                   f"{', '.join(done_by.get(t.id, []))} | "
                   f"{'' if result.found.get(t.id) is None else result.found[t.id]} |")
    out += ["", "## Paths and schedule", "", f"![paths]({files['paths'].name})", "",
            f"![replay]({files['replay'].name})", "",
            f"![gantt]({files['gantt'].name})", "", "## MRTA processes", ""]
    for i, p in enumerate(result.processes):
        alloc = ", ".join(f"{t}: {'+'.join(rs)}" for t, rs in p.assignments.items()) or "none"
        out += [f"### {i + 1}. t = {p.t:.2f} s, auctioneer {p.auctioneer}",
                "", f"Trigger: {'; '.join(p.reasons)}. Allocation: {alloc}."
                + (f" Missing bids: {', '.join(p.missing)}." if p.missing else ""), "",
                rate_table_markdown(result, i), ""]
    faults = [e for e in result.events if e["kind"] in (
        "robot_failure", "obstacle_appeared", "obstacle_found", "skill_degradation",
        "takeover", "auctioneer_elected", "node_crashed")]
    if faults:
        out += ["## Faults and recoveries", ""]
        out += [f"- t = {float(e['t']):.2f} s: {e['kind']}"
                + (f" ({e['robot']})" if e.get("robot") else "") for e in faults]
        out.append("")
    out += ["## Files", "", f"- [timeline.json]({files['timeline_json'].name}), "
            f"[timeline.csv]({files['timeline_csv'].name}): every event",
            f"- [processes.json]({files['processes'].name}): rate tables and allocations",
            f"- [{files['mcap'].name}]({files['mcap'].name}): the run as an MCAP recording "
            "(Foxglove's schemas: poses, map, tasks, events); `bnmrta serve` replays it",
            "- `kb/`: each robot's knowledge base (SQLite); `records.sqlite`: the mission's "
            "attempts as training records for `bnmrta train`", ""]
    return "\n".join(out)
