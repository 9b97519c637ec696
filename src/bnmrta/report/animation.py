"""`replay.gif`: the run in motion, like the thesis's Figs. 8.4 and 9.6 come alive.

Drawn from a `MissionResult` with matplotlib (Agg, blitting) and encoded with Pillow (no
ffmpeg needed): the map with its obstacles (grey known, red dashed unknown to the robots, from
the moment they exist; orange what a robot sensed), each robot's path so far and where it is
(a cross once it failed), each task's point coloured by its status, and the mission time. The
states come from the same fold the console uses (`bnmrta.serve.view.MissionView`), so the
animation and the dashboard agree frame by frame.

>>> import tempfile, pathlib
>>> from bnmrta.io.mission_file import load_mission
>>> from bnmrta.mission.simulate import run_mission
>>> result = run_mission(load_mission("missions/ch8_distributed.yaml"))
>>> frames = replay_frames(result, frames=10)
>>> len(frames), frames[0].t, frames[-1].t == result.end_time
(10, 0.0, True)
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Rectangle
from PIL import Image

from bnmrta.io.files import write_atomic
from bnmrta.serve.view import MissionView

if TYPE_CHECKING:
    from bnmrta.mission.result import MissionResult

#: frames of a replay and their rate: a 60 s mission plays in 9 s
FRAMES, FPS = 90, 10
TASK_COLORS = {"pending": "0.65", "released": "tab:blue", "allocated": "tab:purple",
               "in progress": "tab:orange", "completed": "tab:green", "cancelled": "black"}
_COLORS = [f"C{i}" for i in range(10)]


@dataclass(frozen=True)
class ReplayFrame:
    """The state drawn in one frame: at mission time `t`."""

    t: float
    robots: list[dict[str, Any]]
    tasks: list[dict[str, Any]]
    obstacles: list[dict[str, Any]]


def replay_frames(result: MissionResult, frames: int = FRAMES) -> list[ReplayFrame]:
    """The states at `frames` evenly spaced times from 0 to the end of the run."""
    end = max(result.end_time, 1e-9)
    times = [end * k / max(1, frames - 1) for k in range(frames)]
    events = sorted(result.events, key=lambda e: float(e.get("t", 0.0)))
    poses = sorted(result.trajectory, key=lambda p: p[0])
    view = MissionView(result.mission)
    out, i, j = [], 0, 0
    for ft in times:
        while i < len(events) and float(events[i].get("t", 0.0)) <= ft + 1e-9:
            view.apply(events[i])
            i += 1
        while j < len(poses) and poses[j][0] <= ft + 1e-9:
            t, rid, x, y = poses[j]
            view.move(t, rid, x, y)
            j += 1
        out.append(ReplayFrame(ft, view.part("robots"), view.part("tasks"),
                               view.part("obstacles")))
    return out


def write_animation(result: MissionResult, path: Path, frames: int = FRAMES,
                    fps: int = FPS) -> Path:
    """Write the animated replay (GIF); returns its path.

    The axes, grid, legend and the obstacles of the start are drawn once; each frame restores
    that background and draws only what moves (blitting), then Pillow encodes the frames."""
    m = result.mission
    states = replay_frames(result, frames)
    fig, ax = plt.subplots(figsize=(5.6, 5.6), dpi=80)
    (x0, y0), (x1, y1) = MissionView(m).snapshot()["mission"]["bounds"]
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.grid(alpha=0.25)
    ax.set_xlabel("x (in)")
    ax.set_ylabel("y (in)")
    ax.set_title(f"{m.name} (o robot, * task)", fontsize=10)
    order = {r.id: i for i, r in enumerate(m.robots)}
    paths = {rid: [(p[2], p[3], p[0]) for p in result.trajectory if p[1] == rid]
             for rid in order}
    for o in states[0].obstacles:
        if o["active"]:
            ax.add_patch(_patch(o))
    for t in states[0].tasks:
        ax.annotate(t["id"], t["target"], textcoords="offset points", xytext=(5, 4),
                    fontsize=7)
    for rid, i in order.items():     # legend entries only
        ax.plot([], [], "o", color=_COLORS[i % 10], ms=6, label=rid)
    ax.legend(loc="upper right", fontsize=6, ncol=2 if len(order) > 6 else 1)
    lines = {rid: ax.plot([], [], "-", color=_COLORS[i % 10], lw=1.5, animated=True)[0]
             for rid, i in order.items()}
    dots = {rid: ax.plot([], [], "o", color=_COLORS[i % 10], ms=7, animated=True)[0]
            for rid, i in order.items()}
    labels = {rid: ax.text(0, 0, rid, fontsize=7, fontweight="bold", animated=True)
              for rid in order}
    stars = {t["id"]: ax.plot(*t["target"], "*", ms=12, mec="black", mew=0.4,
                              animated=True)[0] for t in states[0].tasks}
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9,
                    bbox={"facecolor": "white", "alpha": 0.8, "lw": 0}, animated=True)
    fig.tight_layout()
    fig.canvas.draw()
    canvas: Any = fig.canvas
    background = canvas.copy_from_bbox(fig.bbox)
    late: dict[str, Rectangle] = {}
    images: list[Image.Image] = []
    try:
        for s in states:
            canvas.restore_region(background)
            for o in s.obstacles:
                if o["active"] and o["id"] not in {x["id"] for x in states[0].obstacles
                                                   if x["active"]}:
                    if o["id"] not in late:
                        late[o["id"]] = _patch(o)
                        ax.add_patch(late[o["id"]])
                        late[o["id"]].set_animated(True)
                    ax.draw_artist(late[o["id"]])
            for t in s.tasks:
                if t["id"] not in stars:     # a task added at run time
                    stars[t["id"]] = ax.plot(*t["target"], "*", ms=12, mec="black", mew=0.4,
                                             animated=True)[0]
                stars[t["id"]].set_color(TASK_COLORS.get(t["status"], "0.65"))
                stars[t["id"]].set_markeredgecolor("black")
                ax.draw_artist(stars[t["id"]])
            for r in s.robots:
                pts = [(x, y) for x, y, ts in paths[r["id"]] if ts <= s.t + 1e-9]
                if pts:
                    lines[r["id"]].set_data([p[0] for p in pts], [p[1] for p in pts])
                dots[r["id"]].set_data([r["x"]], [r["y"]])
                dots[r["id"]].set_marker("X" if r["status"] in ("failed", "crashed") else "o")
                labels[r["id"]].set_position((r["x"] + 0.8, r["y"] + 0.8))
                for a in (lines[r["id"]], dots[r["id"]], labels[r["id"]]):
                    ax.draw_artist(a)
            done = sum(t["status"] == "completed" for t in s.tasks)
            clock.set_text(f"t = {s.t:6.1f} s   {done}/{len(s.tasks)} tasks done")
            ax.draw_artist(clock)
            canvas.blit(fig.bbox)
            images.append(Image.frombuffer("RGBA", canvas.get_width_height(),
                                           bytes(canvas.buffer_rgba())).convert("RGB"))
    finally:
        plt.close(fig)
    buf = io.BytesIO()
    # one palette for every frame, from the last (it shows the most): quick and no flicker
    pal = images[-1].quantize(colors=96, method=Image.Quantize.MEDIANCUT)
    gif = [im.quantize(palette=pal, dither=Image.Dither.NONE) for im in images]
    gif[0].save(buf, format="GIF", save_all=True, append_images=gif[1:],
                duration=round(1000 / fps), loop=0, optimize=False)
    write_atomic(path, buf.getvalue())
    return path


def _patch(o: dict[str, Any]) -> Rectangle:
    (a, b), (c, d) = o["box"]
    style: dict[str, Any] = (
        {"color": "tab:orange", "alpha": 0.6} if o["source"] == "sensed" else
        {"color": "0.4", "alpha": 0.8} if o["known"] else
        {"facecolor": "none", "edgecolor": "tab:red", "ls": "--", "lw": 1.2})
    return Rectangle((a, b), c - a, d - b, **style)
