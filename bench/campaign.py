"""Campaign speed: one mission inside a campaign worker, scaling over workers, throughput.

    python3 scripts/dev.py bench bench/campaign.py                  # all three, ~5-10 min
    python3 scripts/dev.py bench bench/campaign.py --only mission   # or scaling, throughput
    python3 scripts/dev.py bench bench/campaign.py --throughput 400

* mission: the Chapter 9 mission (6 robots, 7 tasks) and generated 6-robot, 7-task search and
  rescue missions, run the way a campaign worker runs them (`runs.run_unit`) against the same
  missions run one by one as `bnmrta run` does today (`run_mission`); median wall of each.
* scaling: the same units on a LocalCluster of 1 and then 2 worker processes; missions per
  second of each, and the ratio.
* throughput: N missions of the quick campaign's families (exact/networks/expert) on 2 workers;
  seconds, missions per second, and the time 10,000 would take at that rate.
* profile (only with --only profile): where a mission's CPU time goes, per part.
* against (only with --only against --ref REF): the same missions in a campaign worker with
  this tree's code and with git REF's (`git archive`, e.g. main), in alternating child
  processes, CPU median of each; the ratio is REF's time over this tree's.
* builds (only with --only builds): the same, the plain build (this interpreter, or
  `--plain-python`'s) against the compiled one (`--compiled-python`, default `.venv-compiled`,
  which `python3 scripts/dev.py compiled -c pass` makes; `docs/compiled.md`). Each side runs
  on its own environment's interpreter, which the output names, so interpreters compare too.

Run under the compiled build (`python3 scripts/dev.py compiled bench/campaign.py ...`), every
figure is the compiled build's; the last line says which build ran.

Every figure is measured in the same run as its baseline; the machine's load average is printed
with them (the build machine is shared).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

from bnmrta.core.domain import Mission
from bnmrta.core.tables import TableSet, expert_tables
from bnmrta.evaluation.campaign import Cell, PolicySpec, Unit
from bnmrta.evaluation.cluster import dask_client
from bnmrta.evaluation.families import generate
from bnmrta.evaluation.runs import run_policy, run_unit
from bnmrta.io.mission_file import load_mission
from bnmrta.io.tables_file import mission_tables
from bnmrta.mission.simulate import run_mission

ROOT = Path(__file__).resolve().parent.parent
SAR = Cell("search_rescue", "search_rescue", ())
WAREHOUSE = Cell("warehouse", "warehouse", ())
POLICY = PolicySpec()
#: the shipped campaigns' budget of MRTA processes per run (a livelock is stopped there)
BUDGET = 60


def _median_ms(fn: object, repeat: int) -> tuple[float, float]:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        ts.append(time.perf_counter() - t0)
    return 1000 * statistics.median(ts), 1000 * min(ts)


def bench_mission(repeat: int) -> None:
    warnings.simplefilter("ignore")
    ch9 = load_mission(ROOT / "missions" / "ch9_search_and_rescue.yaml")
    ch9_tables = mission_tables(ch9)
    tables = {"expert": expert_tables()}
    print("| mission | run one by one (`run_mission`) median / min | in a campaign worker "
          "(`run_unit`) median / min | ratio |")
    print("|---|---:|---:|---:|")
    base = _median_ms(lambda: run_mission(ch9, tables=ch9_tables), repeat)
    worker = _median_ms(lambda: run_policy(ch9, ch9_tables), repeat)
    print(f"| Chapter 9 (6 x 7, nominal world) | {base[0]:.0f} / {base[1]:.0f} ms | "
          f"{worker[0]:.0f} / {worker[1]:.0f} ms | {base[0] / worker[0]:.2f} |")
    for seed in (1, 2, 4):
        m = generate("search_rescue", seed)
        base = _median_ms(lambda m=m: run_mission(m, tables=tables["expert"]), repeat)
        unit = Unit(SAR, seed)
        worker = _median_ms(lambda unit=unit: run_unit(unit, [POLICY], tables, ["expert"],
                                                       "bench", {}), repeat)
        print(f"| search_rescue seed {seed} ({len(m.robots)} x {len(m.tasks)}, uncertain) | "
              f"{base[0]:.0f} / {base[1]:.0f} ms | {worker[0]:.0f} / {worker[1]:.0f} ms | "
              f"{base[0] / worker[0]:.2f} |")


def bench_profile(repeat: int) -> None:
    """CPU time per part of a mission: wrappers around the agents' and the world's busiest
    methods (the outermost wrapped call counts; the rest is runtime machinery)."""
    import collections
    import functools

    import bnmrta.agents.decision as dec
    import bnmrta.agents.execution as ex
    import bnmrta.agents.framework as fw
    import bnmrta.agents.mrta as mrta
    import bnmrta.world.sim as ws

    acc: collections.Counter[str] = collections.Counter()
    depth = [0]

    def wrap(obj: object, name: str, label: str) -> None:
        f = getattr(obj, name)

        @functools.wraps(f)
        def g(*a: object, **k: object) -> object:
            if depth[0]:
                return f(*a, **k)
            depth[0] += 1
            t0 = time.process_time()
            try:
                return f(*a, **k)
            finally:
                acc[label] += time.process_time() - t0
                depth[0] -= 1
        setattr(obj, name, g)

    for obj, name, label in (
            (mrta, "allocate", "allocator"), (dec.SuccessRateAgent, "_compute", "bids"),
            (dec.ReallocationAgent, "_recheck", "re-allocation checks"),
            (dec.ReallocationAgent, "_map", "re-allocation on map change"),
            (ws.World, "_apply_step", "world motion ticks"), (ex.SensorAgent, "_scan",
                                                              "range scans and map updates"),
            (ex.ConditionAgent, "check", "condition checks and estimates"),
            (fw.RobotNode, "_heartbeat", "heartbeats"),
            (fw.BackupAgent, "_check", "backup checks")):
        wrap(obj, name, label)
    warnings.simplefilter("ignore")
    for label, m in (("Chapter 9", load_mission(ROOT / "missions" /
                                                "ch9_search_and_rescue.yaml")),
                     ("search_rescue seed 4", generate("search_rescue", 4))):
        tables = mission_tables(m) if label == "Chapter 9" else expert_tables()
        run_policy(m, tables)
        acc.clear()
        t0 = time.process_time()
        for _ in range(repeat):
            r = run_policy(m, tables)
        total = (time.process_time() - t0) / repeat
        parts = ", ".join(f"{k} {1000 * v / repeat:.0f} ms" for k, v in acc.most_common())
        rest = 1000 * (total - sum(acc.values()) / repeat)
        print(f"- {label} ({r.events_run} events): {1000 * total:.0f} ms of CPU: {parts}, "
              f"the rest (runtime, messages, other agents) {rest:.0f} ms")


def _worker_cases() -> list[tuple[str, Mission, TableSet]]:
    ch9 = load_mission(ROOT / "missions" / "ch9_search_and_rescue.yaml")
    cases = [("Chapter 9 (6 x 7, nominal world)", ch9, mission_tables(ch9))]
    for family, seed in (("search_rescue", 1), ("search_rescue", 2), ("search_rescue", 4),
                         ("warehouse", 1)):
        m = generate(family, seed)
        cases.append((f"{family} seed {seed} ({len(m.robots)} x {len(m.tasks)}, uncertain)",
                      m, expert_tables()))
    return cases


def bench_worker_cpu(repeat: int) -> None:
    """One JSON line, the last of the output (HiGHS may print before it): CPU median (ms) of
    each case in a campaign worker (`runs.run_policy`), after one warm-up run (the child of
    `bench_against`)."""
    import json

    warnings.simplefilter("ignore")
    out: dict[str, float] = {}
    for name, m, tables in _worker_cases():
        run_policy(m, tables, max_processes=BUDGET)
        ts = []
        for _ in range(repeat):
            t0 = time.process_time()
            run_policy(m, tables, max_processes=BUDGET)
            ts.append(time.process_time() - t0)
        out[name] = 1000 * statistics.median(ts)
    print(json.dumps(out))


def bench_against(ref: str, rounds: int, repeat: int) -> None:
    """This tree against git `ref`: `bench_worker_cpu` in child processes, the two sources
    alternating (`rounds` each, the order flipped every round), medians of the rounds."""
    from revision import THIS_TREE, alternate

    got, _ = alternate(ref, [__file__, "--only", "worker-cpu", "--repeat", str(repeat)], rounds)
    _print_ratios(got, ref, THIS_TREE, rounds, repeat)


def _print_ratios(got: dict[str, list[dict[str, float]]], base: str, new: str, rounds: int,
                  repeat: int) -> None:
    """The table of `bench_worker_cpu` children's medians, `base` against `new`."""
    print(f"| mission (CPU median of {rounds} runs of {repeat}) | {base} | {new} | ratio |")
    print("|---|---:|---:|---:|")
    for case in got[base][0]:
        a = statistics.median(r[case] for r in got[base])
        b = statistics.median(r[case] for r in got[new])
        print(f"| {case} | {a:.0f} ms | {b:.0f} ms | {a / b:.2f} |")


def bench_builds(compiled_python: Path, plain_python: Path | None, rounds: int,
                 repeat: int) -> None:
    """The plain build (this interpreter, or `plain_python`'s environment) against the
    compiled one, alternating child processes the way `bench_against` does, CPU medians of
    the rounds. Each side runs on its environment's interpreter, so two interpreters compare
    too (`docs/compiled.md`)."""
    import json
    import subprocess

    for python in (compiled_python, plain_python):
        if python is not None and not python.exists():
            sys.exit(f"--only builds: {python} is missing (the compiled build: "
                     "`python3 scripts/dev.py compiled -c pass`)")
    pythons: dict[str, Path] = {}
    for python in (plain_python or Path(sys.executable), compiled_python):
        # each side named by its build and the interpreter it runs on
        made = subprocess.run([str(python), "-c", "import os, platform, sys, bnmrta; print("
                               "'compiled' if bnmrta.compiled() else 'plain', "
                               "platform.python_version(), "
                               "os.path.realpath(sys._base_executable))"],
                              check=True, capture_output=True, text=True)
        build, version, exe = made.stdout.split()
        pythons[f"{build} on {exe} {version}"] = python
    if len(pythons) < 2:
        sys.exit("--only builds: both sides are the same build on the same interpreter")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["OPENBLAS_NUM_THREADS"] = "1"
    got: dict[str, list[dict[str, float]]] = {k: [] for k in pythons}
    for i in range(rounds):
        order = list(pythons.items())
        for name, python in (order if i % 2 == 0 else order[::-1]):
            done = subprocess.run([str(python), __file__, "--only", "worker-cpu", "--repeat",
                                   str(repeat)], env=env, check=True, capture_output=True,
                                  text=True, cwd=ROOT)
            got[name].append(json.loads(done.stdout.strip().splitlines()[-1]))
    base, new = pythons
    _print_ratios(got, base, new, rounds, repeat)


def _units(n: int, start: int = 0) -> list[Unit]:
    cells = (SAR, WAREHOUSE)
    return [Unit(cells[i % 2], start + i // 2) for i in range(n)]


def _on_cluster(workers: int, units: list[Unit]) -> float:
    """Wall seconds to run the units on a fresh local cluster (started before the clock)."""
    tables = {"expert": expert_tables()}
    with dask_client(None, workers) as client:
        client.wait_for_workers(workers)
        shared = client.scatter(tables, broadcast=True)
        # warm every worker (imports, caches) before timing
        client.gather(client.map(run_unit, _units(workers, 10_000), pure=False,
                                 policies=[POLICY], tables=shared, table_refs=["expert"],
                                 campaign="warm", world={}, max_processes=BUDGET))
        t0 = time.perf_counter()
        futs = client.map(run_unit, units, pure=False, policies=[POLICY], tables=shared,
                          table_refs=["expert"], campaign="bench", world={},
                          max_processes=BUDGET)
        client.gather(futs)
        return time.perf_counter() - t0


def bench_scaling(n: int) -> None:
    units = _units(n)
    one = _on_cluster(1, units)
    two = _on_cluster(2, units)
    print(f"| {n} missions | 1 worker {one:.1f} s ({n / one:.2f}/s) | 2 workers {two:.1f} s "
          f"({n / two:.2f}/s) | **{one / two:.2f}x** |")


def bench_throughput(n: int) -> None:
    units = _units(n, 20_000)
    wall = _on_cluster(2, units)
    print(f"| {n} missions of the quick families, 2 workers | {wall:.1f} s | "
          f"{n / wall:.2f} missions/s | 10,000 in {10_000 / (n / wall) / 60:.0f} min |")


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("mission", "scaling", "throughput", "profile",
                                       "against", "builds", "worker-cpu"))
    ap.add_argument("--ref", default="main", help="git revision for --only against")
    ap.add_argument("--rounds", type=int, default=5, help="alternations for --only against")
    ap.add_argument("--compiled-python", type=Path,
                    default=ROOT / ".venv-compiled" / "bin" / "python",
                    help="the compiled build's interpreter for --only builds")
    ap.add_argument("--plain-python", type=Path, default=None,
                    help="the plain build's interpreter for --only builds (default: this one)")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--scaling", type=int, default=80, help="missions for the scaling test")
    ap.add_argument("--throughput", type=int, default=200, help="missions for throughput")
    args = ap.parse_args(argv)
    if args.only in (None, "mission"):
        bench_mission(args.repeat)
    if args.only in (None, "scaling"):
        print()
        bench_scaling(args.scaling)
    if args.only in (None, "throughput"):
        print()
        bench_throughput(args.throughput)
    if args.only == "profile":
        bench_profile(args.repeat)
    if args.only == "worker-cpu":
        bench_worker_cpu(args.repeat)
        return 0
    if args.only == "against":
        bench_against(args.ref, args.rounds, args.repeat)
    if args.only == "builds":
        bench_builds(args.compiled_python, args.plain_python, args.rounds, args.repeat)
    import bnmrta

    build = "compiled" if bnmrta.compiled() else "plain"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\nMachine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"load average {load:.1f} at the end, Python {platform.python_version()}, "
          f"{build} build")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
