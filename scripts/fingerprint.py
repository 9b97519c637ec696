"""Fingerprints of simulated runs, to show that a speed-up changed nothing a run does.

    python3 scripts/fingerprint.py --save /tmp/before.json          # on the old code
    python3 scripts/fingerprint.py --check /tmp/before.json         # on the new code

Runs the shipped missions (seed 0), generated missions of every family (nominal and uncertain
worlds, seeds 0-9), the first chaos scenarios of seed 2026 (lossy networks, crashes, faults),
runs made as a campaign worker makes them (`evaluation.runs.run_policy`, knowledge bases in
memory: the shipped missions and every family's seeds 10-15 under three policies) and runs in
which single agents are killed (`kills`: their backups take over), and hashes what each run
did: its verdict and end time, every MRTA process (rates to the last bit, allocations), the
world's event log, completions, attempts, trajectory and the network's copies between nodes
(sent, lost, duplicated). The simulator's own bookkeeping (events run, local messages and the
deliveries count, which includes them) is left out, so fewer idle timer events or local
messages do not count as a change; anything a robot or the world did does. `--check` prints
the runs whose hash differs and exits 1 if any does.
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
#: agents killed in the `kills` runs (each run kills three, drawn from those the mission's
#: robots have), the missions, and the runs per mission
KILLED = ("drive", "condition", "exchange", "planning", "success_rate", "task_allocation",
          "sensor", "map_update", "task_list", "reallocation", "arm", "camera")
KILL_MISSIONS, KILL_RUNS = ("ch9_search_and_rescue", "ch8_distributed", "ch8_decentralized",
                            "ch8_centralized", "search_rescue:1", "warehouse:1"), 4
WORKER_SEEDS = range(10, 16)
#: (allocation, rates) of the worker runs
POLICIES = (("exact", "networks"), ("exact", "cost"), ("greedy", "networks"))
#: event fields measured on the wall clock (a solver's time), not part of what a run did
WALL = frozenset({"seconds"})


def _digest(r: Any) -> str:
    procs = [(p.process, p.t, p.auctioneer, p.tasks, p.robots, [[x.hex() for x in row]
             for row in p.rates], sorted(p.assignments.items()), p.missing,
              sorted(p.kept.items()), p.solver) for p in r.processes]
    net = {k: v for k, v in r.network.items() if k not in ("local", "delivered")}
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
    jobs += [("kills", name, i) for name in KILL_MISSIONS for i in range(KILL_RUNS)]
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
    elif kind == "kills":
        r = _kills_run(name, n)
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


def _kills_run(name: str, n: int) -> Any:
    """Run `n` of a mission with three agents killed (robot, agent and time drawn)."""
    from bnmrta.agents.settings import Settings
    from bnmrta.agents.setups import build_node
    from bnmrta.core.tables import expert_tables
    from bnmrta.evaluation.families import generate
    from bnmrta.io.mission_file import load_mission
    from bnmrta.io.tables_file import mission_tables
    from bnmrta.mission.simulate import run_mission
    if ":" in name:
        family, seed = name.split(":")
        m, tables = generate(family, int(seed)), expert_tables()
    else:
        m = load_mission(ROOT / "missions" / f"{name}.yaml")
        tables = mission_tables(m)
    has = _agents_of(m, Settings.from_mission(m, tables), build_node)
    rng = random.Random(f"{name}/{n}")
    kills = []
    for _ in range(3):
        rid = rng.choice(sorted(has))
        agent = rng.choice([a for a in KILLED if a in has[rid]])
        kills.append((rng.choice((2.0, 3.0, 5.5, 7.25, 10.0, 12.0, 15.5)), rid, agent))
    return run_mission(m, tables=tables, kills=kills, kb_dir=":memory:")


def _agents_of(m: Any, settings: Any, build_node: Any) -> dict[str, set[str]]:
    """The agents each robot of `m` runs (its node built on a throw-away runtime)."""
    from bnmrta.agents.framework import RobotContext
    from bnmrta.kb import KnowledgeBase
    from bnmrta.runtime.sim import SimRuntime
    out = {}
    for r in m.robots:
        kb = KnowledgeBase(":memory:", r.id)
        node = build_node(RobotContext(r.id, SimRuntime(), kb, settings))
        out[r.id] = {a.name for a in node.agents()}
        kb.close()
    return out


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
