"""Success-rate benchmark: bnmrta's exact engine against pyAgrum and pgmpy on the same queries.

For N robots x N tasks (N = 10, 100, 1000), every task needing three skills, the engine
(`success_rate_matrix`) computes the whole matrix; pyAgrum (LazyPropagation) and pgmpy
(VariableElimination) answer P(C=Yes, H=Yes | A, B, D, E, J, L, N) one pair at a time on a
sample of the same pairs, and the sampled values are checked against the engine's.

    OPENBLAS_NUM_THREADS=1 python bench/success_rates.py [--quick]
    OPENBLAS_NUM_THREADS=1 python bench/success_rates.py --quick --against main [--rounds 5]

`--against REF` times the engine alone (the whole matrix of each size) with this tree's code
and with git REF's (`git archive`), in alternating child processes (CPU medians of the rounds;
the ratio is REF's time over this tree's), so a change to the engine shows what it cost the
big matrix on a shared machine.

Fairness: each reference engine is built once per distinct task network (a task's network
depends only on its ordered skill triple here, since the robots carry no skill-condition
overrides or failures, so K tables do not vary by robot) and reused: per pair only the evidence
changes and inference re-runs. Building the engines is timed separately.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from bnmrta.core.domain import Robot, RobotType, Task  # noqa: E402
from bnmrta.core.inference import success_rate_matrix  # noqa: E402
from bnmrta.core.network import TaskNetwork, build_task_network, posterior_success  # noqa: E402
from bnmrta.core.tables import TableSet, expert_tables  # noqa: E402

SKILLS = ("driving", "camera", "arm", "sensor", "gripper", "lidar")
TARGET_SECONDS_1000 = 0.5
TARGET_SPEEDUP = 1000.0


def team(n: int, rng: np.random.Generator) -> tuple[list[Robot], list[Task], np.ndarray]:
    robots = []
    for i in range(n):
        skills = tuple(s for s in SKILLS if rng.random() < 0.7) or ("driving",)
        robots.append(Robot(id=f"R{i + 1}", type=RobotType.MT if rng.random() < 0.3
                            else RobotType.ST, other_tasks=int(rng.integers(0, 4)),
                            skills=skills, battery=float(rng.uniform(2.0, 5.0)),
                            position=(0.0, 0.0)))
    tasks = [Task(id=f"T{j + 1}", skills=tuple(str(s) for s in rng.choice(SKILLS, 3,
                                                                           replace=False)),
                  target=(0.0, 0.0)) for j in range(n)]
    travel = rng.uniform(0.0, 50.0, size=(n, n))
    return robots, tasks, travel


def bench_tables() -> TableSet:
    """The expert tables with a non-uniform P(D | C), so the D term does not cancel."""
    ts = expert_tables()
    d = np.vstack([np.linspace(2.0, 1.0, ts.n_cost_bins), np.linspace(1.0, 2.0, ts.n_cost_bins)])
    return ts.with_tables(name="bench", d=d / d.sum(axis=1, keepdims=True))


def timed(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Median wall time of `repeats` calls, and the last result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


# --------------------------------------------------------------------------- references
class AgrumRef:
    """One LazyPropagation per distinct task network, reused across pairs."""

    def __init__(self) -> None:
        import pyagrum as gum

        self.gum = gum
        self.engines: dict[tuple[str, ...], Any] = {}

    def engine(self, net: TaskNetwork) -> Any:
        key = net.skills
        if key not in self.engines:
            gum = self.gum
            bn = gum.BayesNet(net.task_id)
            for n in net.nodes:
                bn.add(gum.LabelizedVariable(n.name, n.label, list(n.states)))
            for p, c in net.edges:
                bn.addArc(p, c)
            for n in net.nodes:
                cpt = bn.cpt(n.name)
                axes = [*n.parents, n.name]
                cpt[:] = np.ascontiguousarray(
                    np.transpose(n.cpt, [axes.index(v) for v in reversed(cpt.names)]))
            ie = gum.LazyPropagation(bn)
            ie.addJointTarget({"C", "H"})
            ie.setEvidence(dict(net.evidence))
            ie.makeInference()  # builds the junction tree: part of the set-up, not the query
            self.engines[key] = (bn, ie)
        return self.engines[key][1]

    def query(self, ie: Any, evidence: dict[str, int]) -> float:
        ie.updateEvidence(evidence)
        ie.makeInference()
        return float(ie.jointPosterior({"C", "H"})[{"C": 0, "H": 0}])


class PgmpyRef:
    """One VariableElimination per distinct task network, reused across pairs."""

    def __init__(self) -> None:
        from pgmpy.factors.discrete import TabularCPD
        from pgmpy.inference import VariableElimination
        from pgmpy.models import DiscreteBayesianNetwork

        self.cpd, self.ve, self.model = TabularCPD, VariableElimination, DiscreteBayesianNetwork
        self.engines: dict[tuple[str, ...], Any] = {}

    def engine(self, net: TaskNetwork) -> Any:
        key = net.skills
        if key not in self.engines:
            model = self.model(list(net.edges))
            cpds = []
            for n in net.nodes:
                cards = [net.node(p).card for p in n.parents]
                values = n.cpt.reshape(-1, n.card).T  # (child, parents with the last fastest)
                names = {v: list(net.node(v).states) for v in (n.name, *n.parents)}
                cpds.append(self.cpd(n.name, n.card, values, evidence=list(n.parents) or None,
                                     evidence_card=cards or None, state_names=names))
            model.add_cpds(*cpds)
            self.engines[key] = self.ve(model)
        return self.engines[key]

    def query(self, ve: Any, evidence: dict[str, str]) -> float:
        q = ve.query(["C", "H"], evidence=evidence, joint=True, show_progress=False)
        return float(q.get_value(C="Yes", H="Yes"))


# --------------------------------------------------------------------------- one size
def run_size(n: int, n_agrum: int, n_pgmpy: int, repeats: int, seed: int,
             agrum: AgrumRef | None, pgmpy: PgmpyRef | None) -> dict[str, Any]:
    rng = np.random.default_rng(seed + n)
    robots, tasks, travel = team(n, rng)
    ts = bench_tables()
    t_engine, rates = timed(lambda: success_rate_matrix(robots, tasks, ts, travel), repeats)
    res: dict[str, Any] = {"n": n, "pairs": n * n, "engine_s": t_engine,
                           "engine_pair_s": t_engine / (n * n)}
    all_pairs = n * n
    pick = rng.choice(all_pairs, size=min(max(n_agrum, n_pgmpy), all_pairs), replace=False)
    pick = pick[np.argsort(pick % n, kind="stable")]  # group by task: engine reuse

    def nets(k: int) -> list[tuple[int, int, TaskNetwork]]:
        out = []
        for flat in pick[:k]:
            i, j = divmod(int(flat), n)
            out.append((i, j, build_task_network(tasks[j], robots[i], ts, robots,
                                                 float(travel[i, j]))))
        return out

    for label, ref, k in (("agrum", agrum, n_agrum), ("pgmpy", pgmpy, n_pgmpy)):
        if ref is None or k == 0:
            continue
        sample = nets(min(k, all_pairs))
        t0 = time.perf_counter()
        engines = [ref.engine(net) for _, _, net in sample]
        t_build = time.perf_counter() - t0
        evs: list[Any] = [dict(net.evidence) if label == "agrum" else net.evidence_states()
                          for _, _, net in sample]
        t0 = time.perf_counter()
        vals = [ref.query(e, ev) for e, ev in zip(engines, evs, strict=True)]
        t_query = time.perf_counter() - t0
        diff = max(abs(v - rates[i, j]) for v, (i, j, _) in zip(vals, sample, strict=True))
        res[label] = {"sampled": len(sample), "engines": len(ref.engines), "build_s": t_build,
                      "pair_s": t_query / len(sample), "max_abs_diff": diff}
        ref.engines.clear()
    sample = nets(min(n_pgmpy or 50, all_pairs))
    t0 = time.perf_counter()
    vals = [posterior_success(net) for _, _, net in sample]
    t_oracle = time.perf_counter() - t0
    res["oracle"] = {"sampled": len(sample), "pair_s": t_oracle / len(sample),
                     "max_abs_diff": max(abs(v - rates[i, j])
                                         for v, (i, j, _) in zip(vals, sample, strict=True))}
    return res


def _us(s: float) -> str:
    return f"{s * 1e6:10.3f} us"


def report(rows: Sequence[dict[str, Any]]) -> bool:
    ok = True
    for r in rows:
        print(f"\n{r['n']} robots x {r['n']} tasks ({r['pairs']} pairs, 3 skills each)")
        print(f"  engine  whole matrix {r['engine_s'] * 1e3:9.3f} ms   per pair "
              f"{_us(r['engine_pair_s'])}")
        for label in ("agrum", "pgmpy", "oracle"):
            if label not in r:
                continue
            x = r[label]
            name = {"agrum": "pyAgrum LazyPropagation", "pgmpy": "pgmpy VariableElimination",
                    "oracle": "bnmrta brute-force oracle"}[label]
            ratio = x["pair_s"] / r["engine_pair_s"]
            extra = (f", {x['engines']} engines built in {x['build_s']:.2f} s"
                     if "engines" in x else "")
            print(f"  {name:27s} per pair {_us(x['pair_s'])}  = {ratio:12.0f} x engine  "
                  f"[{x['sampled']} sampled pairs{extra}; max |diff| "
                  f"{x['max_abs_diff']:.1e}]")
            if x["max_abs_diff"] > 1e-12:
                ok = False
                print(f"  !! {name} disagrees with the engine")
        if r["n"] == 1000:
            hit = r["engine_s"] <= TARGET_SECONDS_1000
            print(f"  target 1000x1000 <= {TARGET_SECONDS_1000} s: "
                  f"{'met' if hit else 'MISSED'} ({r['engine_s']:.3f} s)")
        if "agrum" in r and r["n"] == 1000:
            sp = r["agrum"]["pair_s"] / r["engine_pair_s"]
            print(f"  target >= {TARGET_SPEEDUP:.0f}x pyAgrum per pair: "
                  f"{'met' if sp >= TARGET_SPEEDUP else 'MISSED'} ({sp:.0f}x)")
    return ok


def engine_cpu(sizes: Sequence[int], repeats: int, seed: int) -> None:
    """One JSON line: the CPU median (ms) of the engine's whole matrix per size (the child of
    `against`)."""
    import json

    ts = bench_tables()
    out: dict[str, float] = {}
    for n in sizes:
        robots, tasks, travel = team(n, np.random.default_rng(seed + n))
        success_rate_matrix(robots, tasks, ts, travel)
        times = []
        for _ in range(repeats):
            t0 = time.process_time()
            success_rate_matrix(robots, tasks, ts, travel)
            times.append(time.process_time() - t0)
        out[f"{n} x {n}"] = 1000 * statistics.median(times)
    print(json.dumps(out))


def against(ref: str, sizes: Sequence[int], rounds: int, repeats: int, seed: int) -> None:
    """`engine_cpu` with this tree's source and REF's, alternating (the order flipped every
    round), medians of the rounds."""
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from revision import THIS_TREE, alternate

    got, _ = alternate(ref, [__file__, "--engine-cpu", "--sizes", ",".join(map(str, sizes)),
                             "--repeats", str(repeats), "--seed", str(seed)], rounds,
                       threads=True)
    print(f"| engine, whole matrix (CPU median of {rounds} rounds of {repeats}) | {ref} | "
          "this tree | ratio |")
    print("|---|---:|---:|---:|")
    for case in got[ref][0]:
        a = statistics.median(r[case] for r in got[ref])
        b = statistics.median(r[case] for r in got[THIS_TREE])
        print(f"| {case} | {a:.2f} ms | {b:.2f} ms | {a / b:.2f} |")
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sampled pairs and repeats")
    ap.add_argument("--sizes", default="10,100,1000")
    ap.add_argument("--seed", type=int, default=2023)
    ap.add_argument("--against", metavar="REF", help="the engine alone, this tree against REF")
    ap.add_argument("--rounds", type=int, default=5, help="alternations for --against")
    ap.add_argument("--repeats", type=int, default=0, help="timed calls per size (child)")
    ap.add_argument("--engine-cpu", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    n_agrum, n_pgmpy, repeats = (200, 20, 3) if args.quick else (2000, 200, 7)
    repeats = args.repeats or repeats
    if args.engine_cpu:
        engine_cpu(sizes, repeats, args.seed)
        return 0
    if args.against:
        against(args.against, sizes, args.rounds, repeats, args.seed)
        return 0
    print(f"python {platform.python_version()}, numpy {np.__version__}, "
          f"{os.cpu_count()} CPUs, OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    agrum: AgrumRef | None
    pgm: PgmpyRef | None
    try:
        agrum = AgrumRef()
        import pyagrum
        print(f"pyAgrum {getattr(pyagrum, '__version__', '?')}")
    except ImportError:
        agrum = None
        print("pyAgrum not installed: skipped")
    try:
        pgm = PgmpyRef()
        import pgmpy
        print(f"pgmpy {pgmpy.__version__}")
    except ImportError:
        pgm = None
        print("pgmpy not installed: skipped")
    rows = [run_size(n, min(n_agrum, n * n), min(n_pgmpy, n * n), repeats, args.seed, agrum,
                     pgm) for n in sizes]
    ok = report(rows)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
