"""Knowledge base costs, this tree against a git revision (alternating child processes, CPU
medians), for the calls a mission makes most:

    python3 scripts/dev.py bench bench/kb.py --ref main             # ~1 min
    python3 scripts/dev.py bench bench/kb.py --ref main --rounds 7

* open: a robot's KB in memory opened and seeded from Chapter 9 as a campaign worker does it
  (`mission.node.open_kb`), then closed;
* drive: a robot's KB in memory taking what a moving robot's agents write and read each tick
  (its pose and battery, a peer's pose, its own row read back, a meta value written and read,
  the robot list's tasks every tenth tick), 500 ticks;
* award (file): a live robot's KB file taking an award as `ExchangeAgent.receive_task` writes
  it (the award key and the award, every robot's task, every task's holders, one of each
  changed), in one transaction, 200 awards;
* award, one meta statement (file, this tree only): the same with `set_meta_values`.

Prints a Markdown table: each case's CPU median per call in each source, and the ratio (the
revision's time over this tree's).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = ("open", "drive", "award (file)", "award, one meta statement (file)")


def _cpu_us(fn: Callable[[], object], calls: int, repeat: int) -> float:
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.process_time()
        for _ in range(calls):
            fn()
        ts.append(time.process_time() - t0)
    return 1e6 * statistics.median(ts) / calls


def child(repeat: int) -> None:
    """One JSON line: each case's CPU median (microseconds per call)."""
    warnings.simplefilter("ignore")
    from bnmrta.io.mission_file import load_mission
    from bnmrta.kb import KnowledgeBase
    from bnmrta.mission.node import open_kb

    m = load_mission(ROOT / "missions" / "ch9_search_and_rescue.yaml")
    rids = [r.id for r in m.robots]
    out: dict[str, float] = {}

    def open_close() -> None:
        kb, _ = open_kb(m, rids[0], Path(":memory:"), fresh=True, durable=False)
        kb.close()
    out["open"] = _cpu_us(open_close, 50, repeat)

    def drive() -> None:
        kb, _ = open_kb(m, rids[0], Path(":memory:"), fresh=True, durable=False)
        for tick in range(500):
            t = 0.1 * tick
            kb.update_robot(rids[0], position=(t, -t), battery=3.3 - 1e-4 * tick, seen_at=t)
            kb.update_robot(rids[1 + tick % 5], position=(-t, t), seen_at=t)
            kb.robot_record(rids[0])
            kb.set_meta("round_seen", tick)
            kb.get_meta("round_seen")
            if tick % 10 == 0:
                kb.robot_tasks()
        kb.close()
    out["drive"] = _cpu_us(drive, 2, repeat)

    with tempfile.TemporaryDirectory(prefix="bnmrta-kb-bench-") as tmp:
        kb = KnowledgeBase(Path(tmp) / "R1.sqlite", rids[0])
        kb.seed(m.robots, m.tasks)
        tids = [t.id for t in m.tasks]
        n = [0]

        def award_writes(one_statement: bool) -> None:
            n[0] += 1
            k = n[0]
            # every robot holds a task; one robot and one task change with each award
            held = {r: tids[(i + (k if i == 0 else 0)) % len(tids)] for i, r in enumerate(rids)}
            holders: dict[str, list[str]] = {t: [] for t in tids}
            for r, t in held.items():
                holders[t].append(r)
            key = [k, 0, rids[0]]
            award = {"process": f"{k}:{rids[0]}", "round": 1, "task": held[rids[0]],
                     "team": [rids[0]]}
            with kb.transaction():
                if one_statement:
                    kb.set_meta_values({"award_key": key, "award": award})
                else:
                    kb.set_meta("award_key", key)
                    kb.set_meta("award", award)
                kb.set_robot_tasks(dict(held))
                kb.set_holders(holders)
        out["award (file)"] = _cpu_us(lambda: award_writes(False), 200, repeat)
        if hasattr(kb, "set_meta_values"):
            out["award, one meta statement (file)"] = _cpu_us(lambda: award_writes(True), 200,
                                                               repeat)
        kb.close()
    print(json.dumps(out))


def against(ref: str, rounds: int, repeat: int) -> None:
    from revision import THIS_TREE, alternate

    got, loads = alternate(ref, [__file__, "--child", "--repeat", str(repeat)], rounds)
    print(f"CPU medians of {rounds} alternating rounds ({repeat} repeats each); load average "
          f"{min(loads):.1f}-{max(loads):.1f}")
    print(f"| case (per call) | {ref} | this tree | {ref} / this tree |")
    print("|---|---:|---:|---:|")
    for case in CASES:
        mine = statistics.median(r[case] for r in got[THIS_TREE])
        if case in got[ref][0]:
            theirs = statistics.median(r[case] for r in got[ref])
            print(f"| {case} | {theirs:.0f} us | {mine:.0f} us | {theirs / mine:.2f} |")
        else:
            print(f"| {case} | - | {mine:.0f} us | - |")


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ref", default="main", help="git revision to compare with")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args.repeat)
    else:
        against(args.ref, args.rounds, args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
