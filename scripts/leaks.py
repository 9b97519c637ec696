"""Check that a campaign worker's missions leave nothing behind in memory.

    python3 scripts/leaks.py                          # the plain build
    python3 scripts/dev.py compiled scripts/leaks.py  # the compiled build

A campaign worker runs thousands of missions in one process, so a mission whose objects
outlive it grows the worker until it runs out of memory. Each mission (Chapter 9, and a
generated mission of every family in the uncertain world) is run as a worker runs it
(`evaluation.runs.run_policy`, knowledge bases in memory) once to warm the caches, then
`--runs` more times. After every run the cyclic garbage collector runs in full, and the check
counts the objects it tracks and the live instances of the package's classes. It fails
(exit 1) when a mission's own objects (its agents, contexts, knowledge bases, runtime or
world) survive a run, or when the tracked objects grow between the first and the last
repeated run. Why a build can leak where the other does not: `docs/compiled.md`.
"""

from __future__ import annotations

import argparse
import gc
import sys
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def _missions() -> list[tuple[str, Any, Any]]:
    from bnmrta.core.tables import expert_tables
    from bnmrta.evaluation.families import FAMILIES, generate
    from bnmrta.io.mission_file import load_mission
    from bnmrta.io.tables_file import mission_tables

    ch9 = load_mission(ROOT / "missions" / "ch9_search_and_rescue.yaml")
    out = [("ch9_search_and_rescue", ch9, mission_tables(ch9))]
    out += [(f"{family}:1", generate(family, 1), expert_tables()) for family in sorted(FAMILIES)]
    return out


def _mission_instances() -> Counter[str]:
    """Live instances of the classes of which one mission makes its own: none may outlive
    the mission (a subclass counts as its kind: every agent is an `Agent`)."""
    from bnmrta.agents.framework import Agent, RobotContext, RobotNode
    from bnmrta.kb import KnowledgeBase
    from bnmrta.mission.monitor import Monitor
    from bnmrta.runtime.sim import SimRuntime
    from bnmrta.world.sim import World

    kinds = (Agent, RobotContext, RobotNode, KnowledgeBase, SimRuntime, World, Monitor)
    found: Counter[str] = Counter()
    for obj in gc.get_objects():
        for kind in kinds:
            if isinstance(obj, kind):
                found[kind.__name__] += 1
    return found


def _tracked() -> int:
    gc.collect()
    return len(gc.get_objects())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=4,
                        help="runs of each mission after its warm-up")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import bnmrta
    from bnmrta.evaluation.runs import run_policy

    build = "compiled" if bnmrta.compiled() else "plain"
    failed = False
    for name, mission, tables in _missions():
        run_policy(mission, tables, max_processes=60)
        counts = []
        for _ in range(args.runs):
            run_policy(mission, tables, max_processes=60)
            counts.append(_tracked())
        alive = _mission_instances()
        grown = counts[-1] - counts[0]
        bad = bool(alive) or grown > 0
        failed |= bad
        left = ", ".join(f"{n} {kind}" for kind, n in sorted(alive.items())) or "none"
        print(f"{'LEAK' if bad else 'ok  '} {build} {name}: objects tracked after runs "
              f"2-{args.runs + 1}: {counts[0]} .. {counts[-1]} ({grown:+d}); "
              f"mission objects left: {left}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
