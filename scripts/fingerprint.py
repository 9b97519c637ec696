"""Fingerprints of simulated runs, to show that a speed-up changed nothing a run does.

    python3 scripts/fingerprint.py --save /tmp/before.json          # on the old code
    python3 scripts/fingerprint.py --check /tmp/before.json         # on the new code

Runs the shipped missions (seed 0), generated missions of every family (nominal and uncertain
worlds, seeds 0-9), the first chaos scenarios of seed 2026 (lossy networks, crashes, faults) and
runs made as a campaign worker makes them (`evaluation.runs.run_policy`, knowledge bases in
memory: the shipped missions and every family's seeds 10-15 under three policies), and hashes
what each run did: its verdict and end time, every MRTA process (rates to the last bit,
allocations), the world's event log, completions, attempts, trajectory and the network's
message counts between nodes. The simulator's own bookkeeping (events run, local messages) is
left out, so fewer idle timer events do not count as a change; anything a robot or the world
did does. `--check` prints the runs whose hash differs and exits 1 if any does.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import random
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
FAMILY_SEEDS = range(10)
CHAOS_SEED, CHAOS_RUNS = 2026, 60
WORKER_SEEDS = range(10, 16)
#: (allocation, rates) of the worker runs
POLICIES = (("exact", "networks"), ("exact", "cost"), ("greedy", "networks"))
#: event fields measured on the wall clock (a solver's time), not part of what a run did
WALL = frozenset({"seconds"})


def _digest(r: Any) -> str:
    procs = [(p.process, p.t, p.auctioneer, p.tasks, p.robots, [[x.hex() for x in row]
             for row in p.rates], sorted(p.assignments.items()), p.missing,
              sorted(p.kept.items()), p.solver) for p in r.processes]
    net = {k: v for k, v in r.network.items() if k != "local"}
    events = [{k: v for k, v in e.items() if k not in WALL} for e in r.events]
    body = [r.verdict, r.success, r.end_time.hex(), procs, events, sorted(r.completed.items()),
            sorted(r.found.items()), r.trajectory, r.attempts, net, r.violations]
    text = json.dumps(body, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _jobs() -> list[tuple[str, str, int]]:
    jobs = [("shipped", p.stem, 0) for p in sorted((ROOT / "missions").glob("*.yaml"))]
    from bnmrta.evaluation.families import FAMILIES
    jobs += [("family", name, s) for name in FAMILIES for s in FAMILY_SEEDS]
    jobs += [("chaos", str(CHAOS_SEED), i) for i in range(CHAOS_RUNS)]
    jobs += [("worker", f"{p.stem}/{a}/{r}", 0) for p in sorted((ROOT / "missions").glob("*.yaml"))
             for a, r in POLICIES]
    jobs += [("worker", f"{name}/{a}/{r}", s) for name in FAMILIES for s in WORKER_SEEDS
             for a, r in POLICIES]
    return jobs


def _run(job: tuple[str, str, int]) -> tuple[str, str]:
    warnings.simplefilter("ignore")
    kind, name, n = job
    from bnmrta.mission.simulate import run_mission
    if kind == "shipped":
        from bnmrta.io.mission_file import load_mission
        r = run_mission(load_mission(ROOT / "missions" / f"{name}.yaml"), seed=0)
    elif kind == "family":
        from bnmrta.core.tables import expert_tables
        from bnmrta.evaluation.families import generate
        m = generate(name, n)
        r = run_mission(m, m.seed, tables=expert_tables(), stall_limit=120.0)
    elif kind == "worker":
        r = _worker_run(name, n)
    else:
        from bnmrta.io.mission_file import load_mission
        from bnmrta.mission import chaos
        shipped = [load_mission(p) for p in sorted((ROOT / "missions").glob("*.yaml"))]
        rng = random.Random(int(name))
        for _ in range(n + 1):
            sc = chaos.draw(rng, shipped)
        r = run_mission(sc.mission, seed=sc.seed, stall_limit=chaos.STALL_LIMIT)
    return f"{kind}:{name}:{n}", _digest(r)


def _worker_run(name: str, seed: int) -> Any:
    """A shipped mission (seed 0) or a family's mission under one policy, in a worker's way."""
    from bnmrta.core.tables import expert_tables
    from bnmrta.evaluation.families import FAMILIES, generate
    from bnmrta.evaluation.runs import run_policy
    from bnmrta.io.mission_file import load_mission
    from bnmrta.io.tables_file import mission_tables
    base, allocation, rates = name.split("/")
    if base in FAMILIES:
        m, tables = generate(base, seed), expert_tables()
    else:
        m = load_mission(ROOT / "missions" / f"{base}.yaml")
        tables = mission_tables(m)
    m = m.model_copy(update={"allocation": allocation, "rates": rates})
    return run_policy(m, tables, max_processes=60)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--save", type=Path)
    g.add_argument("--check", type=Path)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    with ProcessPoolExecutor(a.jobs) as pool:
        got = dict(pool.map(_run, _jobs(), chunksize=4))
    if a.save:
        a.save.write_text(json.dumps(got, indent=1) + "\n")
        print(f"{len(got)} runs fingerprinted into {a.save}")
        return 0
    want = json.loads(a.check.read_text())
    bad = [k for k in want if got.get(k) != want[k]]
    for k in bad:
        print(f"differs: {k}")
    print(f"{len(want) - len(bad)} of {len(want)} runs identical")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
