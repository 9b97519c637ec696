"""Loading mission files at scale: read + parse, validation, and the whole `load_mission`.

Synthetic missions with N robots (driving plus camera or arm, flow-style YAML lines, spread over
a square map that grows with N) and N / 10 tasks (a seventh of them two-robot MR tasks, a third
released when an earlier one completes), written once as YAML and as JSON. Each size is loaded
`--repeats` times; the median is printed with the time per robot and the ratio to the smallest
size, so linear loading shows as a flat time per robot. Run:

    python3 scripts/dev.py bench bench/loading.py                    # 1k, 10k, 40k robots
    python3 scripts/dev.py bench bench/loading.py --sizes 1000 10000 --repeats 3

The input limits (docs/mission-format.md) allow 100,000 robots; nothing here changes them.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from bnmrta.io.files import read_document
from bnmrta.io.mission_file import load_mission, mission_from_document


def synthetic_document(n_robots: int) -> dict[str, Any]:
    """A valid mission document: N robots and N / 10 tasks on a map that grows with N."""
    half = math.ceil(2.0 * math.sqrt(n_robots)) + 10
    side = 2 * half - 4
    robots = []
    for i in range(n_robots):
        x, y = -half + 2 + (i * 7) % side, -half + 2 + (i * 13) % side
        robots.append({"id": f"R{i + 1}", "skills": ["driving", "camera" if i % 2 else "arm"],
                       "battery": round(3.05 + (i % 30) / 100, 2), "position": [x, y]})
    tasks = []
    for j in range(max(n_robots // 10, 1)):
        x, y = -half + 3 + (j * 11) % side, -half + 3 + (j * 5) % side
        task: dict[str, Any] = {"id": f"T{j + 1}", "robots": 2 if j % 7 == 3 else 1,
                                "skills": ["driving", "camera" if j % 2 else "arm"],
                                "target": [x + 0.5, y + 0.5]}
        if j % 3 == 2:
            task["release"] = f"completed:T{j}"
        tasks.append(task)
    return {"name": f"loading-{n_robots}", "cpts": "expert",
            "map": {"bounds": [[-half, -half], [half, half]], "resolution": 1.0},
            "robots": robots, "tasks": tasks}


def write_files(doc: dict[str, Any], folder: Path) -> dict[str, Path]:
    """The document as YAML (one flow-style line per robot and task) and as JSON."""
    n = len(doc["robots"])
    head = {k: v for k, v in doc.items() if k not in ("robots", "tasks")}
    lines = [yaml.safe_dump(head, default_flow_style=None, sort_keys=False).rstrip(), "robots:"]
    lines += ["  - " + json.dumps(r) for r in doc["robots"]]
    lines.append("tasks:")
    lines += ["  - " + json.dumps(t) for t in doc["tasks"]]
    paths = {"yaml": folder / f"m{n}.yaml", "json": folder / f"m{n}.json"}
    paths["yaml"].write_text("\n".join(lines) + "\n")
    paths["json"].write_text(json.dumps(doc))
    return paths


def timed(fn: Any, repeats: int) -> float:
    """Median wall time of `repeats` calls."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def measure(n: int, folder: Path, repeats: int) -> list[dict[str, Any]]:
    doc = synthetic_document(n)
    paths = write_files(doc, folder)
    rows = []
    for fmt, path in paths.items():
        parsed = read_document(path)
        parse = timed(lambda p=path: read_document(p), repeats)
        validate = timed(lambda d=parsed, p=path: mission_from_document(d, str(p)), repeats)
        total = timed(lambda p=path: load_mission(p), repeats)
        rows.append({"n": n, "format": fmt, "bytes": path.stat().st_size,
                     "tasks": len(doc["tasks"]), "parse": parse, "validate": validate,
                     "total": total})
    return rows


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 40000])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"# Python {platform.python_version()}, yaml with libyaml: {yaml.__with_libyaml__}")
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sorted(args.sizes):
            for row in measure(n, Path(tmp), args.repeats):
                rows.append(row)
                print(f"{row['n']:>7} robots {row['format']:>4}: {row['bytes'] / 2**20:6.2f} MiB, "
                      f"parse {row['parse']:7.3f} s, validate {row['validate']:7.3f} s, "
                      f"load_mission {row['total']:7.3f} s", flush=True)
    print()
    print("| robots | tasks | format | file (MiB) | parse (s) | validate (s) | load_mission (s) "
          "| us per robot | x smallest |")
    print("|---:|---:|---|---:|---:|---:|---:|---:|---:|")
    first = {r["format"]: r for r in rows if r["n"] == min(args.sizes)}
    for r in rows:
        per = r["total"] / r["n"] * 1e6
        base = first[r["format"]]["total"] / first[r["format"]]["n"] * 1e6
        print(f"| {r['n']} | {r['tasks']} | {r['format'].upper()} | {r['bytes'] / 2**20:.2f} "
              f"| {r['parse']:.3f} | {r['validate']:.3f} | {r['total']:.3f} | {per:.1f} "
              f"| {per / base:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
