"""Training benchmark: bnmrta's EM against pyAgrum's and pgmpy's EM on the same records in one run.

The thesis's 9039 records to the -55860 threshold (26 EM iterations).

    OPENBLAS_NUM_THREADS=1 python bench/training.py [--repeats 7] [--tasks T1 ...] [--full]

bnmrta runs the thesis's model: one shared G per number of skills, one shared H, F per task, C, D
and the skill conditions fixed, starting from the tables the thesis's code ran with; the result is
checked against Tables 10.1-10.10. Neither reference can tie tables across tasks, so each gets one
network per task (seven networks, its only form) and runs 26 iterations on each, from the expert
tables (pgmpy rejects the thesis's unnormalised H table), learning every table of the network
(neither can hold some tables fixed):

- pyAgrum 3.3.1 `BNLearner` with EM (`useEM(1e-12, noise=0)`, `EMsetMaxIter(n)`), the records as
  a CSV with ``?`` for unknown cells; the timing includes reading the CSV. It needs a smoothing
  prior (weight 1e-9) because no record has A > 0 or B = MT, and it refuses to estimate the C rows
  of parents that never occur.
- pgmpy 1.1.2 `DiscreteEM` (its `ExpectationMaximization` is deprecated and the same code). It
  drops the 24 (Task 7: 12) Fact 2 rows whose D is unknown: it cannot take partly missing columns.

Times are process CPU time by default (`--clock wall` for wall time): on a shared machine it is
what stays stable, and every engine runs on one thread (numpy with one BLAS thread, pyAgrum
`setNumberOfThreads(1)`, pgmpy `n_jobs=1`).

Both references take seconds per iteration per task, so by default each runs 1 and 3 iterations
per task: half the difference is the cost of one more iteration, and 26 iterations are ESTIMATED
as t(1) + 25 [t(3) - t(1)] / 2 (printed as estimates). `--full` measures 26 instead.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import itertools  # noqa: E402
import logging  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from bnmrta.core.tables import TableSet, expert_tables, thesis_as_run_tables  # noqa: E402
from bnmrta.io.tables_file import load_tables  # noqa: E402
from bnmrta.learning import (  # noqa: E402
    APPENDIX_A_SKILLS,
    THESIS,
    EMLearner,
    Priors,
    Record,
    Sharing,
    augment,
    read_appendix_a,
)
from bnmrta.learning.em import _encode, task_skills  # noqa: E402

THRESHOLD = -55860.0
ITERATIONS = 26
TARGET_SECONDS = 0.3
TARGET_SPEEDUP_PGMPY = 50.0
TASKS = {f"T{n}": s for n, s in APPENDIX_A_SKILLS.items()}


#: The clock every timing uses: process CPU time by default (robust on a shared machine; every
#: engine runs on one thread), or wall time with --clock wall.
CLOCK: Callable[[], float] = time.process_time


def now() -> float:
    return CLOCK()


def timed(fn: Callable[[], Any], repeats: int) -> tuple[list[float], Any]:
    times, out = [], None
    for _ in range(repeats):
        t0 = now()
        out = fn()
        times.append(now() - t0)
    return times, out


# --------------------------------------------------------------------------- the networks
def network(task: str) -> tuple[dict[str, int], dict[str, list[str]], dict[str, np.ndarray]]:
    """One task's network as (cardinalities, parents, expert tables [parents..., child])."""
    ts = expert_tables()
    skills = TASKS[task]
    k = len(skills)
    nd, ne = ts.n_cost_bins, ts.n_battery_bins
    js, ks = [f"J{i}" for i in range(k)], [f"K{i}" for i in range(k)]
    card = {"A": 4, "B": 2, "C": 2, "D": nd, "E": ne, "F": 2, "G": 2, "H": 2,
            **dict.fromkeys(js, 2), **dict.fromkeys(ks, 2)}
    parents: dict[str, list[str]] = {
        "A": [], "B": [], "C": ["A", "B"], "D": ["C"], "E": [], "F": ["D", "E"],
        "G": ["C", *ks], "H": ["C", "F", "G"], **{j: [] for j in js},
        **{kk: [j] for j, kk in zip(js, ks, strict=True)}}
    prior_j = {"driving": 0.999, "camera": 0.5, "arm": 0.5, "sensor": 0.999}
    tables: dict[str, np.ndarray] = {
        "A": np.full(4, 0.25), "B": np.array([0.999, 0.001]), "C": ts.c, "D": ts.d,
        "E": np.full(ne, 1.0 / ne), "F": ts.f_for(task), "G": ts.g_for(task, k),
        "H": ts.h_for(task)}
    for i, s in enumerate(skills):
        tables[js[i]] = np.array([prior_j[s], 1.0 - prior_j[s]])
        tables[ks[i]] = ts.k_for(s)
    return card, parents, tables


def observed_rows(records: Sequence[Record], task: str) -> list[dict[str, int | None]]:
    """The task's records as state indices (None = unknown) of A, B, C, D, E, H, J0..."""
    from bnmrta.core.tables import battery_bin, cost_bin

    rows = []
    for r in records:
        if r.task != task:
            continue
        row: dict[str, int | None] = {
            "A": r.a_state, "B": None if r.b is None else ("ST", "MT").index(r.b),
            "C": None if r.c is None else int(not r.c),
            "D": None if r.d is None else int(cost_bin(r.d)),
            "E": None if r.e is None else int(battery_bin(r.e)),
            "H": None if r.h is None else int(not r.h)}
        for i, s in enumerate(TASKS[task]):
            v = r.skills.get(s)
            row[f"J{i}"] = None if v is None else int(not v)
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- bnmrta
def ours(records: list[Record], repeats: int) -> dict[str, Any]:
    init = thesis_as_run_tables()

    def fit() -> EMLearner:
        return EMLearner(init, until_ll=THRESHOLD, tol=None, max_iter=100).fit(records, TASKS)

    fit()  # warm-up (imports, caches)
    times, em = timed(fit, repeats)
    trained = load_tables("thesis-trained")
    ts: TableSet = em.tables_
    err = max([float(np.abs(ts.f_for(t) - trained.f_for(t)).max()) for t in TASKS]
              + [float(np.abs(ts.g[s] - trained.g[s]).max()) for s in ("k=2", "k=3")]
              + [float(np.abs(ts.h["*"] - trained.h["*"]).max())])
    per_task = Sharing(f="task", g="task", h="task")
    pt_times, _ = timed(lambda: EMLearner(expert_tables(), sharing=per_task, tol=None,
                                          max_iter=ITERATIONS).fit(records, TASKS), repeats)
    # where the time goes: encoding (once per fit) and one more iteration
    spec = task_skills(TASKS)
    enc_times, _ = timed(lambda: _encode(records, spec, init, Priors(), "error"), repeats)
    longer, _ = timed(lambda: EMLearner(init, tol=None, max_iter=ITERATIONS + 100).fit(
        records, TASKS), max(1, repeats // 2))
    return {"times": times, "n_iter": em.n_iter_, "ll": em.log_likelihood_, "err": err,
            "per_task_times": pt_times, "encode": enc_times,
            "per_iter": (statistics.median(longer) - statistics.median(times)) / 100,
            "patterns": em.n_patterns_}


# --------------------------------------------------------------------------- pyAgrum
def pyagrum_runner(records: list[Record], task: str, tmp: Path) -> Callable[[int], float] | None:
    """A function that runs pyAgrum's EM for n iterations on one task and returns its time."""
    try:
        import pyagrum as gum
    except ImportError:
        return None
    card, parents, tables = network(task)
    bn = gum.BayesNet(task)
    for v, n in card.items():
        bn.add(gum.LabelizedVariable(v, v, [str(i) for i in range(n)]))
    for v, ps in parents.items():
        for p in ps:
            bn.addArc(p, v)
    for v, arr in tables.items():
        order = [*parents[v], v]
        for idx in itertools.product(*[range(card[x]) for x in order]):
            bn.cpt(v)[dict(zip(order, (int(i) for i in idx), strict=True))] = float(arr[idx])
    path = tmp / f"{task}.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(card))
        for row in observed_rows(records, task):
            w.writerow(["?" if row.get(v) is None else row[v] for v in card])

    def run(iterations: int) -> float:
        t0 = now()
        learner = gum.BNLearner(str(path), bn, ["?"])
        learner.useEM(1e-12, 0.0)
        learner.EMsetMaxIter(iterations)
        # pyAgrum refuses a table row whose parents never occur (C given A > 0 or B = MT):
        # a negligible smoothing prior lets it learn; our EM keeps such rows as they were.
        learner.useSmoothingPrior(1e-9)
        learner.setNumberOfThreads(1)
        learner.learnParameters(bn, False)
        dt = now() - t0
        assert learner.EMnbrIterations() == iterations, learner.EMStateMessage()
        return dt

    return run


# --------------------------------------------------------------------------- pgmpy
def pgmpy_runner(records: list[Record], task: str) -> Callable[[int], float] | None:
    """A function that runs pgmpy's EM for n iterations on one task and returns its time."""
    try:
        import pandas as pd
        from pgmpy.factors.discrete import TabularCPD
        from pgmpy.models import DiscreteBayesianNetwork
        from pgmpy.parameter_estimator import DiscreteEM
    except ImportError:
        return None
    logging.getLogger("pgmpy").setLevel(logging.ERROR)
    card, parents, tables = network(task)
    latent = {"F", "G", *[v for v in card if v.startswith("K")]}
    model = DiscreteBayesianNetwork([(p, v) for v, ps in parents.items() for p in ps],
                                    latents=latent)
    observed = [v for v in card if v not in latent]
    rows = observed_rows(records, task)
    df = pd.DataFrame([[np.nan if r[v] is None else r[v] for v in observed] for r in rows],
                      columns=observed)
    names = {v: list(range(n)) for v, n in card.items()}
    init = {}
    for v in latent | {"H"}:
        init[v] = TabularCPD(v, card[v], tables[v].reshape(-1, card[v]).T,
                             evidence=parents[v] or None,
                             evidence_card=[card[p] for p in parents[v]] or None,
                             state_names={x: names[x] for x in [v, *parents[v]]})

    def run(iterations: int) -> float:
        est = DiscreteEM(state_names={v: names[v] for v in observed},
                         latent_card=dict.fromkeys(latent, 2), max_iter=iterations, atol=0.0,
                         init_cpds=dict(init), show_progress=False)
        t0 = now()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est.fit(model, df)
        return now() - t0

    return run


def reference(name: str, make: Callable[[str], Callable[[int], float] | None],
              tasks: Sequence[str], full: bool) -> dict[str, dict[str, float]] | None:
    """Per task: measured 26 iterations (`full`), or t(1), t(3) and the estimate
    t(1) + 25 [t(3) - t(1)] / 2."""
    out: dict[str, dict[str, float]] = {}
    for task in tasks:
        run = make(task)
        if run is None:
            return None
        if full:
            out[task] = {"t26": run(ITERATIONS)}
        else:
            t1, t3 = run(1), run(3)
            per = (t3 - t1) / 2
            out[task] = {"t1": t1, "t3": t3, "per_iter": per, "t26": t1 + (ITERATIONS - 1) * per}
        print(f"  {name} {task}: " + ", ".join(f"{k} {fmt(v)}" for k, v in out[task].items()),
              flush=True)
    return out


# --------------------------------------------------------------------------- report
def fmt(s: float) -> str:
    return f"{s * 1e3:.1f} ms" if s < 1 else f"{s:.2f} s"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--tasks", nargs="*", default=list(TASKS),
                    help="tasks the references run on (default: all seven)")
    ap.add_argument("--full", action="store_true",
                    help="run the references' 26 iterations instead of estimating them from "
                         "1 and 2 (pyAgrum alone then takes ~5-10 minutes)")
    ap.add_argument("--no-pgmpy", action="store_true")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                    help="process CPU time (default; every engine on one thread) or wall time")
    args = ap.parse_args(argv)
    global CLOCK
    CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter

    print(f"python {platform.python_version()}, numpy {np.__version__}, "
          f"{os.cpu_count()} cpus, load {os.getloadavg()[0]:.1f}; clock: {args.clock} time")
    records = augment(read_appendix_a(), TASKS, THESIS)
    print(f"records: {len(records)} (Appendix A augmented, thesis preset)")

    mine = ours(records, args.repeats)
    med = statistics.median(mine["times"])
    best = min(mine["times"])
    print(f"\nbnmrta EM, thesis sharing, to {THRESHOLD:g}: {mine['n_iter']} iterations, "
          f"{mine['patterns']} patterns; median {fmt(med)}, best {fmt(best)} over "
          f"{args.repeats} runs ({fmt(med / mine['n_iter'])} per iteration incl. encoding)")
    print(f"  log-likelihood {mine['ll'][0]:.2f} -> {mine['ll'][-2]:.2f} (last E-step) -> "
          f"{mine['ll'][-1]:.2f}; max |diff| to Tables 10.1-10.10: {mine['err']:.1e}")
    print(f"  encoding the records {fmt(statistics.median(mine['encode']))}, one more iteration "
          f"(E + M) {fmt(mine['per_iter'])}; F, G and H per task instead (26 iterations from "
          f"the expert tables): median {fmt(statistics.median(mine['per_task_times']))}")
    target = "met" if med <= TARGET_SECONDS else "NOT met"
    print(f"  target 26 iterations <= {TARGET_SECONDS} s: {target}")

    refs = args.tasks
    dropped = {t: sum(r.task == t and r.d is None for r in records) for t in refs}
    print(f"\nreferences on {', '.join(refs)}: one network per task, {ITERATIONS} iterations "
          + ("measured" if args.full else "ESTIMATED as t(1) + 25 [t(3) - t(1)] / 2"),
          flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        agr = reference("pyAgrum", lambda t: pyagrum_runner(records, t, Path(tmp)), refs,
                        args.full)
    pg = None if args.no_pgmpy else reference("pgmpy", lambda t: pgmpy_runner(records, t),
                                              refs, args.full)
    if pg is not None:
        print(f"  (pgmpy dropped the rows whose D is unknown: {sum(dropped.values())} of them)")
    for name, res in (("pyAgrum", agr), ("pgmpy", pg)):
        if res is None:
            print(f"{name}: not run (not installed or --no-pgmpy)")
            continue
        total = sum(r["t26"] for r in res.values())
        kind = "measured" if args.full else "estimated"
        if len(res) == len(TASKS):
            line = f"{name}: 26 iterations on all seven tasks {kind} {fmt(total)} = " \
                   f"{total / med:.0f}x ours"
            if name == "pgmpy":
                ok = "met" if total / med >= TARGET_SPEEDUP_PGMPY else "NOT met"
                line += f" (target >= {TARGET_SPEEDUP_PGMPY:g}x: {ok})"
        else:
            line = f"{name}: 26 iterations on {len(res)} task(s) {kind} {fmt(total)} = " \
                   f"{total / med:.0f}x our seven tasks"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
