#!/usr/bin/env python3
"""Read the cost bins of the Chapter 9/10 robots back from the printed success rates.

Chapter 9's map exists only as a picture (Fig. 9.1), so the robots' costs cannot be computed from
the text; but within one table a success rate depends on the cost bin alone (every robot is ST with
no other task and in the 3-4 V battery bin), so each printed value names its bin. For every entry
of every printed Ch 9/10 table this tries the 15 bins (a travel time in the middle of each, bin*3 +
1.5 s) and prints those whose rate matches: Tables 9.x with the thesis-as-run tables to the printed
6 digits (rounded, or truncated as in Tables 9.10/9.11), Tables 10.x with the trained tables to
1e-9. Robot 2 is failed in Tables 9.6-9.8 (Sec. 9.4; its driving then uses Table 6.9).

    python scripts/readback_costs.py            # every table; exit 1 if an entry matches no bin
    python scripts/readback_costs.py --costs 9_3   # a `costs:` block for a mission file
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import warnings
from pathlib import Path

import numpy as np

from bnmrta.core.domain import Mission
from bnmrta.core.inference import success_rate_matrix
from bnmrta.core.tables import TableSet
from bnmrta.io.mission_file import load_mission
from bnmrta.io.tables_file import UnnormalisedTablesWarning, load_tables

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "tests" / "fixtures" / "thesis_rates"
MISSION = ROOT / "missions" / "ch9_search_and_rescue.yaml"
N_BINS, WIDTH = 15, 3.0
#: Tables printed after Robot 2 failed (Sec. 9.4).
FAILED = {"9_6": ("R2",), "9_7": ("R2",), "9_8": ("R2",)}


def representative(b: int) -> float:
    """The travel time used for bin b: the middle of the bin."""
    return b * WIDTH + WIDTH / 2


def printed(name: str) -> tuple[list[str], dict[str, list[float]]]:
    with open(FIXTURES / f"table_{name}.csv", newline="") as f:
        rows = list(csv.reader(f))
    return rows[0][1:], {r[0]: [float(x) for x in r[1:]] for r in rows[1:]}


def matches(rate: float, value: float, chapter10: bool) -> bool:
    if chapter10:
        return abs(rate - value) <= 1e-9
    return (math.isclose(round(rate, 6), value, abs_tol=1e-12)
            or math.isclose(math.floor(rate * 1e6) / 1e6, value, abs_tol=1e-12))


def table_set(name: str) -> TableSet:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnnormalisedTablesWarning)
        return load_tables("thesis-trained" if name.startswith("10_") else "thesis-as-run")


def readback(mission: Mission, name: str) -> dict[str, dict[str, list[int]]]:
    """{robot: {task: the bins whose rate matches the printed value}} for one printed table."""
    task_ids, rows = printed(name)
    failed = FAILED.get(name, ())
    robots = [r.model_copy(update={"failed": r.id in failed}) for r in mission.robots]
    tasks = [mission.task(t) for t in task_ids]
    ts = table_set(name)
    by_bin = np.stack([success_rate_matrix(robots, tasks, ts,
                                           np.full((len(robots), len(tasks)), representative(b)))
                       for b in range(N_BINS)])                      # (bin, robot, task)
    out: dict[str, dict[str, list[int]]] = {}
    for i, r in enumerate(robots):
        vals = rows[r.id]
        out[r.id] = {t: [b for b in range(N_BINS)
                         if matches(float(by_bin[b, i, j]), vals[j], name.startswith("10_"))]
                     for j, t in enumerate(task_ids)}
    return out


def all_tables() -> list[str]:
    names = [p.stem.removeprefix("table_") for p in FIXTURES.glob("table_*.csv")]
    chosen = [n for n in names if n.split("_")[0] in ("9", "10")]
    return sorted(chosen, key=lambda n: tuple(int(x) for x in n.split("_")))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=MISSION,
                    help="mission file giving the robots and tasks (default: %(default)s)")
    ap.add_argument("--costs", metavar="TABLE",
                    help="print a costs: block (bin*3 + 1.5 s) read back from TABLE, e.g. 9_3")
    args = ap.parse_args(argv)
    mission = load_mission(args.mission)
    if args.costs:
        bins = readback(mission, args.costs)
        print(f"costs:   # read back from Table {args.costs.replace('_', '.')}: bin*3 + 1.5 s")
        for rid, row in bins.items():
            block = ", ".join(f"{t}: {representative(b[0]):g}" for t, b in row.items()
                              if len(b) == 1)
            print(f"  {rid}: {{{block}}}")
        return 0
    unmatched = ambiguous = 0
    for name in all_tables():
        bins = readback(mission, name)
        tasks = next(iter(bins.values())).keys()
        print(f"Table {name.replace('_', '.')}" + (f" ({', '.join(FAILED[name])} failed)"
                                                    if name in FAILED else ""))
        print("      " + "".join(f"{t:>10}" for t in tasks))
        for rid, row in bins.items():
            cells: list[str] = []
            for t in tasks:
                found = row[t]
                unmatched += not found
                ambiguous += len(found) > 1
                cells.append("/".join(str(x) for x in found) if found else "NONE")
            print(f"  {rid:<4}" + "".join(f"{c:>10}" for c in cells))
    print(f"{unmatched} entries match no bin; {ambiguous} match more than one")
    return 1 if unmatched else 0


if __name__ == "__main__":
    sys.exit(main())
