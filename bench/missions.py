"""Whole simulated missions at scale: wall time per mission and per MRTA process.

Synthetic distributed missions with N robots and N tasks on an open square map: robots with
driving plus camera or arm, SR tasks and two-robot MR tasks, a third released at the start, a
third at t=10 s, a third when an earlier task completes. Run:

    python3 scripts/dev.py bench bench/missions.py            # 10, 50, 200 robots
    python3 scripts/dev.py bench bench/missions.py --sizes 10 50 --seeds 2

Prints one line per mission and a Markdown table for docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import random
import statistics
import sys
import time
import warnings
from typing import Any

from bnmrta.core.domain import MapSpec, Mission, Robot, Task, WorldSpec
from bnmrta.mission import MissionResult, run_mission


def synthetic_mission(n: int, seed: int = 0) -> Mission:
    """N robots, N tasks; the map grows with N so travel times stay like the thesis's."""
    rng = random.Random(seed)
    half = math.ceil(6.0 * math.sqrt(n)) + 10
    bounds = ((-half, -half), (half, half))

    def point() -> tuple[float, float]:
        return (float(rng.randint(-half + 2, half - 2)), float(rng.randint(-half + 2, half - 2)))

    robots = []
    for i in range(n):
        tool = "camera" if i % 2 == 0 else "arm"
        robots.append(Robot(id=f"R{i + 1}", skills=("driving", tool),
                            battery=round(rng.uniform(3.05, 3.35), 2), position=point()))
    tasks = []
    for j in range(n):
        tool = "camera" if j % 2 == 0 else "arm"
        team = 2 if j % 7 == 3 else 1
        third = j % 3
        if third == 0:
            release: tuple[str, ...] = ("start",)
        elif third == 1:
            release = ("t=10",)
        else:
            release = (f"completed:T{j}",)
        prio = ("high", "medium", "low")[rng.randrange(3)]
        tasks.append(Task(id=f"T{j + 1}", robots=team, skills=("driving", tool),
                          target=point(), priority=prio, release=release))
    return Mission(name=f"synthetic-{n}", robots=tuple(robots), tasks=tuple(tasks),
                   map=MapSpec(bounds=bounds), system="distributed", cpts="expert",
                   world=WorldSpec(time_limit=3600.0), seed=seed)


def measure(n: int, seed: int, min_interval: float) -> dict[str, Any]:
    m = synthetic_mission(n, seed)
    t0 = time.perf_counter()
    r: MissionResult = run_mission(m, seed, settings={"min_interval": min_interval})
    wall = time.perf_counter() - t0
    solver = [float(e.get("seconds", 0.0)) for e in r.events if e["kind"] == "allocation"]
    return {"n": n, "seed": seed, "success": r.success, "verdict": r.verdict, "wall": wall,
            "mission_time": r.end_time, "processes": len(r.processes),
            "per_process": wall / max(len(r.processes), 1),
            "solver_mean": statistics.fmean(solver) if solver else 0.0,
            "solver_max": max(solver, default=0.0), "events": r.events_run,
            "completed": len(r.completed), "tasks": len(m.tasks)}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 50, 200])
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--min-interval", type=float, default=2.0,
                    help="seconds between MRTA processes (triggers meanwhile are merged)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    rows = []
    for n in args.sizes:
        for seed in range(args.seeds):
            row = measure(n, seed, args.min_interval)
            rows.append(row)
            print(f"n={n:4d} seed={seed} {row['verdict']:<20} wall {row['wall']:7.2f} s  "
                  f"mission {row['mission_time']:7.1f} s  processes {row['processes']:4d}  "
                  f"per process {1000 * row['per_process']:7.1f} ms  solver mean "
                  f"{1000 * row['solver_mean']:6.1f} ms max {1000 * row['solver_max']:7.1f} ms"
                  f"  events {row['events']}", flush=True)
    print()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"load average {load:.1f} at the end, Python {platform.python_version()}; "
          f"min_interval {args.min_interval} s")
    print()
    print("| robots = tasks | seed | result | wall (s) | mission time (s) | MRTA processes | "
          "wall / processes (ms) | solver mean / max (ms) | events |")
    print("|---:|---:|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['n']} | {r['seed']} | {r['completed']}/{r['tasks']} tasks, "
              f"{'success' if r['success'] else r['verdict']} | {r['wall']:.2f} | "
              f"{r['mission_time']:.1f} | {r['processes']} | {1000 * r['per_process']:.1f} | "
              f"{1000 * r['solver_mean']:.1f} / {1000 * r['solver_max']:.1f} | {r['events']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
