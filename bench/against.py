"""Whole shipped missions, this tree against an earlier git revision: the CPU time of each run
of `missions/*.yaml` (simulated, seed 0), the two sources in alternating child processes, so
that a shared machine's load falls on both alike. Run:

    python3 scripts/dev.py bench bench/against.py --ref 6936a2d            # ~2 min
    python3 scripts/dev.py bench bench/against.py --ref main --rounds 5 --repeat 3

The revision's `src/` is unpacked with `git archive` and put first on `PYTHONPATH` in its
child; both children read the missions of this tree. A revision from before the mission layer
(`bnmrta.mission_runner.run_mission`) works too. Prints a Markdown table: the CPU medians, the
events each run took, and this tree's time over the revision's.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings
from pathlib import Path
from typing import Any

from revision import THIS_TREE, alternate

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ("ch8_centralized", "ch8_decentralized", "ch8_distributed", "ch9_search_and_rescue",
            "ch9_unknown_obstacle", "ch10_trained")


def child(repeat: int) -> None:
    """One JSON line, the last of the output (HiGHS may print before it): for each mission,
    the CPU median (ms) of `repeat` runs after a warm-up, its event count and its verdict."""
    warnings.simplefilter("ignore")
    import importlib

    from bnmrta.io.mission_file import load_mission
    try:
        run_mission = importlib.import_module("bnmrta.mission").run_mission
    except ImportError:                   # a revision from before the mission layer
        run_mission = importlib.import_module("bnmrta.mission_runner").run_mission

    out: dict[str, Any] = {}
    for name in MISSIONS:
        m = load_mission(ROOT / "missions" / f"{name}.yaml")
        r = run_mission(m, seed=0)
        ts = []
        for _ in range(repeat):
            t0 = time.process_time()
            r = run_mission(m, seed=0)
            ts.append(time.process_time() - t0)
        out[name] = [1000 * statistics.median(ts), getattr(r, "events_run", None), r.verdict]
    print(json.dumps(out))


def against(ref: str, rounds: int, repeat: int) -> None:
    got, loads = alternate(ref, [__file__, "--child", "--repeat", str(repeat)], rounds)
    print(f"CPU medians of {rounds} alternating rounds of {repeat} runs each; load average "
          f"{min(loads):.1f}-{max(loads):.1f}")
    print(f"| mission | {ref} | this tree | this tree / {ref} |")
    print("|---|---:|---:|---:|")
    for name in MISSIONS:
        a = statistics.median(r[name][0] for r in got[ref])
        b = statistics.median(r[name][0] for r in got[THIS_TREE])
        ea, eb = got[ref][0][name][1], got[THIS_TREE][0][name][1]
        print(f"| {name} | {a:.0f} ms ({ea} events) | {b:.0f} ms ({eb} events) | {b / a:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref", default="main", help="the git revision to compare with")
    ap.add_argument("--rounds", type=int, default=3, help="alternations of the two sources")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each mission per round")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.repeat)
    else:
        against(args.ref, args.rounds, args.repeat)


if __name__ == "__main__":
    main()
