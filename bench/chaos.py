"""The chaos campaign at full size: random networks, crashes and faults over the shipped and
generated missions, every run checked (`bnmrta.mission.chaos`; tests/mission/test_chaos.py runs
64 of them in CI). Run:

    python3 scripts/dev.py bench bench/chaos.py --runs 400            # ~10 min on 2 cores
    python3 scripts/dev.py bench bench/chaos.py --runs 40 --seed 7 --jobs 2

Every run is timed without tracing, then (every `--memory-every`-th) run again, identically,
under tracemalloc for its peak. Prints each run that broke something, then the summary as
Markdown for docs/reliability.md. Exit code 1 when any run broke something.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import platform
import random
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from bnmrta.io.mission_file import load_mission
from bnmrta.mission import chaos

ROOT = Path(__file__).resolve().parent.parent


def _one(job: tuple[chaos.Scenario, bool]) -> chaos.Outcome:
    scenario, trace = job
    warnings.simplefilter("ignore")
    out = chaos.run(scenario)
    if trace:
        out.peak = chaos.run(scenario, memory=True).peak
        out.problems = chaos._problems(out, scenario.mission)
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=400)
    ap.add_argument("--seed", type=int, default=2026, help="the campaign's seed")
    ap.add_argument("--memory-every", type=int, default=1,
                    help="trace the memory of every k-th run (0: none)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--generated", type=float, default=0.5,
                    help="share of generated missions (the rest: missions/*.yaml)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    shipped = [load_mission(p) for p in sorted((ROOT / "missions").glob("*.yaml"))]
    rng = random.Random(args.seed)
    t0 = time.perf_counter()
    scenarios = [chaos.draw(rng, shipped, args.generated) for _ in range(args.runs)]
    drawn = time.perf_counter() - t0
    k = args.memory_every
    jobs = [(s, k > 0 and i % k == 0) for i, s in enumerate(scenarios)]
    outcomes: list[chaos.Outcome] = []
    with multiprocessing.Pool(args.jobs) if args.jobs > 1 else _Serial() as pool:
        for i, o in enumerate(pool.imap(_one, jobs)):
            outcomes.append(o)
            if o.problems:
                print(f"run {i}: {o.scenario.label}: {o.verdict} at {o.end_time:.1f} s: "
                      f"{o.problems}", flush=True)
            elif (i + 1) % 50 == 0:
                print(f"{i + 1} runs, {time.perf_counter() - t0:.0f} s", flush=True)
    report(args, outcomes, time.perf_counter() - t0, drawn)
    return 1 if any(o.problems for o in outcomes) else 0


class _Serial:
    """`multiprocessing.Pool`'s imap in this process (--jobs 1)."""

    def __enter__(self) -> _Serial:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def imap(self, fn: Any, items: list[Any]) -> Any:
        return map(fn, items)


def report(args: argparse.Namespace, outcomes: list[chaos.Outcome], wall: float,
           drawn: float) -> None:
    s = chaos.summary(outcomes)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    worst = max(outcomes, key=lambda o: o.wall)
    peak = s["worst_peak"]
    print()
    print(f"Command: python bench/chaos.py --runs {args.runs} --seed {args.seed} "
          f"--memory-every {args.memory_every} --jobs {args.jobs}")
    print(f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"load average {load:.1f} at the end, Python {platform.python_version()}; "
          f"{wall:.0f} s in all ({drawn:.0f} s drawing the scenarios)")
    print()
    print("| | |")
    print("|---|---|")
    print(f"| runs | {s['runs']} ({s['missions']} missions; set-ups "
          f"{', '.join(s['kinds'])}) |")
    print(f"| networks | {_counts(s['networks'])} |")
    print(f"| faults injected | {sum(s['faults'].values())}: {_counts(s['faults'])} |")
    print(f"| runs that broke something | {len(s['failed'])} |")
    print(f"| runs with a task left undone that could not be done | {s['incomplete']} |")
    print(f"| worst wall time | {worst.wall:.1f} s ({worst.scenario.label}) |")
    print(f"| worst simulated end | {s['worst_end']:.0f} s (time limit "
          f"{chaos.TIME_LIMIT:g} s) |")
    traced = (f"{peak / 2**20:.1f} MiB over {s['traced']} traced runs (limit "
              f"{chaos.MEMORY_LIMIT / 2**20:.0f} MiB)" if peak is not None else "not traced")
    print(f"| worst traced memory | {traced} |")


def _counts(d: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(d.items(), key=lambda kv: -kv[1]))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
