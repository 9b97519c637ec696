"""What the world models cost: the same missions and seeds in the nominal, uncertain and truth
worlds, wall time per mission, in one run.

    python3 scripts/dev.py bench bench/world.py               # Chapter 9's mission, 20 seeds
    python3 scripts/dev.py bench bench/world.py --seeds 5

Worlds, on Chapter 9's search-and-rescue mission (6 robots, 7 tasks) with the expert tables:

- nominal: the baseline (the thesis's world);
- uncertain, quiet: the uncertain world with every mechanism off (no Bad conditions, no failed
  uses, stalls, drains or random faults; a present target is spotted at once), the robots
  estimating their conditions: the cost of the machinery alone, on nearly the nominal mission
  (shorter by the looks);
- uncertain: the default uncertain world: outcomes differ, and so does the mission (failures,
  re-allocations, stalled missions that run until the 300 s stall limit);
- truth: outcomes drawn from the expert tables.

Prints, per world, the median and 90th percentile CPU time of a mission (the simulation is
one thread: its CPU time is its wall time on an idle core, and is not inflated by other jobs on
a loaded machine), its ratio to the nominal median, the median wall time, and how the missions
ended.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

from bnmrta.core.domain import Mission
from bnmrta.io.mission_file import load_mission
from bnmrta.mission import run_mission

ROOT = Path(__file__).resolve().parent.parent
QUIET = {"model": "uncertain", "conditions": {"p_bad": {"*": 0.0},
                                              "use_failure": {"good": {"*": 0.0}}},
         "stall": {"good": 0.0}, "detection_rate": {"good": 1e9},
         "battery": {"work_drain": 0.0, "use_drain": {"*": 0.0}},
         "fault_rates": {"robot_failure": 0.0, "skill_degradation": 0.0}}


def worlds(base: Mission) -> dict[str, Mission]:
    def with_world(**w: Any) -> Mission:
        doc = base.model_dump(mode="json")
        doc["world"].update(w)
        doc["cpts"] = "expert"
        return Mission.model_validate(doc)
    return {"nominal": with_world(), "uncertain, quiet": with_world(**QUIET),
            "uncertain": with_world(model="uncertain"),
            "truth": with_world(model="truth", truth_cpts="expert")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base = load_mission(ROOT / "missions" / "ch9_search_and_rescue.yaml")
    ms = worlds(base)
    cpus: dict[str, list[float]] = {k: [] for k in ms}
    walls: dict[str, list[float]] = {k: [] for k in ms}
    ends: dict[str, Counter[str]] = {k: Counter() for k in ms}
    run_mission(ms["nominal"], seed=0)                 # warm caches and imports
    for seed in range(args.seeds):
        for name, m in ms.items():                     # interleaved: load hits all alike
            t, c = time.perf_counter(), time.process_time()
            r = run_mission(m, seed=seed)
            cpus[name].append(time.process_time() - c)
            walls[name].append(time.perf_counter() - t)
            ends[name][r.verdict] += 1
    ref = statistics.median(cpus["nominal"])
    print(f"Chapter 9 search and rescue, expert tables, seeds 0-{args.seeds - 1}\n")
    print("| world | median CPU (ms) | 90th pct CPU (ms) | / nominal | median wall (ms) "
          "| missions |")
    print("|---|---:|---:|---:|---:|---|")
    for name, c in cpus.items():
        c = sorted(c)
        p90 = c[min(len(c) - 1, int(0.9 * len(c)))]
        how = ", ".join(f"{n} {v}" for v, n in ends[name].most_common())
        print(f"| {name} | {1000 * statistics.median(c):.0f} | {1000 * p90:.0f} | "
              f"{statistics.median(c) / ref:.2f} | {1000 * statistics.median(walls[name]):.0f} "
              f"| {how} |")

if __name__ == "__main__":
    main()
