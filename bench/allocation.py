"""Allocation benchmark: the exact solver against the baselines on random heterogeneous teams.

    python bench/allocation.py            # 10x10, 100x100, 1000x1000; mixed and SR-only
    python bench/allocation.py --quick    # fewer repetitions, no 1000x1000 mixed

For each size and kind, every solver runs on the same instances in the same run. Reported: the
median wall time, its ratio to the exact solver's, and the optimality gap against the exact
allocation: in how many runs the rule counts (Rule VI per priority, IV, V) are lexicographically
worse (and, only possible where the exact solver ran out of time, better), how many tasks fewer
are allocated on average, and the median relative Eq. 6.8 shortfall (exact - solver) / exact
over all runs (negative when the solver traded rule counts for rates). The GA gets the exact
solver's time on the same instance times `--ga-factor` (default 1.0), so its gap is at equal
time; "ga x10" gets ten times that (at most 60 s). The exact solver runs with `--exact-limit`
seconds (default 60); "proven" counts the runs it finished with a proof; where it did not, the
others are compared with its (unproven) allocation.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bnmrta.allocation import SOLVERS, Allocation, AllocationProblem

N_SKILLS = 4
GA_X10_CAP = 60.0  # seconds: "ga x10" gets ten times the exact solver's time, at most this


def random_instance(n_robots: int, n_tasks: int, *, mixed: bool, seed: int) -> AllocationProblem:
    """Robots with random skills, tasks needing one or two of them, three priority levels.

    A robot lacking a required skill bids below the threshold (as the task networks make it);
    otherwise its rate is uniform in [0.06, 0.95]. Mixed instances make a third of the tasks MR
    (two or three robots), so demand exceeds supply and Rules VI and V matter.
    """
    rng = np.random.default_rng(seed)
    skills = rng.random((n_robots, N_SKILLS)) < 0.6
    skills[np.arange(n_robots), rng.integers(0, N_SKILLS, n_robots)] = True
    need = np.zeros((n_tasks, N_SKILLS), dtype=bool)
    need[np.arange(n_tasks), rng.integers(0, N_SKILLS, n_tasks)] = True
    need |= rng.random((n_tasks, N_SKILLS)) < 0.15
    capable = (skills[:, None, :] | ~need[None, :, :]).all(axis=2)
    rates = np.where(capable, rng.uniform(0.06, 0.95, (n_robots, n_tasks)),
                     rng.uniform(0.0, 0.04, (n_robots, n_tasks)))
    teams: list[int] = [1] * n_tasks
    if mixed:
        teams = [int(rng.integers(2, 4)) if rng.random() < 1 / 3 else 1 for _ in range(n_tasks)]
    priorities = rng.integers(0, 3, n_tasks).tolist()
    return AllocationProblem.build([f"R{i + 1}" for i in range(n_robots)],
                                   [f"T{j + 1}" for j in range(n_tasks)], rates.round(6), teams,
                                   priorities)


@dataclass
class Row:
    kind: str
    size: str
    solver: str
    seconds: list[float]
    worse_rules: int
    shortfall: list[float]
    runs: int
    fewer_tasks: list[int]
    proven: int = 0
    better_rules: int = 0


def shortfall(best: Allocation, other: Allocation) -> tuple[int, float, int]:
    """(rule counts -1 worse / 0 equal / 1 better, relative Eq. 6.8 shortfall, tasks fewer)."""
    order = (other.key[:3] > best.key[:3]) - (other.key[:3] < best.key[:3])
    rel = (best.objective - other.objective) / best.objective if best.objective > 0 else 0.0
    return order, rel, best.tasks_allocated - other.tasks_allocated


def run(sizes: list[tuple[int, int, bool, int]], ga_factor: float,
        exact_limit: float) -> list[Row]:
    rows: list[Row] = []
    for n_r, n_t, mixed, reps in sizes:
        kind = "mixed" if mixed else "SR"
        size = f"{n_r}x{n_t}"
        names = ["exact", "ga", "ga x10", "greedy", "auction"] + ([] if mixed else ["cbba"])
        acc = {n: Row(kind, size, n, [], 0, [], 0, []) for n in names}
        for rep in range(reps):
            problem = random_instance(n_r, n_t, mixed=mixed, seed=1000 * n_r + rep)
            t0 = time.perf_counter()
            best = SOLVERS["exact"](problem, time_limit=exact_limit)
            exact_time = time.perf_counter() - t0
            acc["exact"].proven += int(best.optimal)
            acc["exact"].seconds.append(exact_time)
            acc["exact"].runs += 1
            acc["exact"].shortfall.append(0.0)
            acc["exact"].fewer_tasks.append(0)
            for name in names[1:]:
                solver: Callable[..., Allocation] = SOLVERS[name.split()[0]]
                kwargs: dict[str, float | int] = {"seed": rep}
                if name == "ga":
                    kwargs["time_limit"] = max(exact_time * ga_factor, 0.01)
                elif name == "ga x10":
                    kwargs["time_limit"] = max(exact_time * ga_factor,
                                               min(10 * exact_time, GA_X10_CAP), 0.01)
                t0 = time.perf_counter()
                got = solver(problem, **kwargs)
                acc[name].seconds.append(time.perf_counter() - t0)
                order, short, fewer = shortfall(best, got)
                acc[name].runs += 1
                acc[name].worse_rules += int(order < 0)
                acc[name].better_rules += int(order > 0)
                acc[name].shortfall.append(short)
                acc[name].fewer_tasks.append(fewer)
        rows.extend(acc.values())
        print_rows(list(acc.values()), header=not rows[:-len(acc)])
    return rows


def print_rows(rows: list[Row], *, header: bool) -> None:
    if header:
        print(f"{'kind':6} {'size':>10} {'solver':8} {'median s':>10} {'x exact':>8} "
              f"{'rules worse':>11} {'better':>6} {'tasks fewer':>11} {'Eq6.8 gap':>10} "
              f"{'proven':>7}")
    exact = statistics.median(next(r for r in rows if r.solver == "exact").seconds)
    for r in rows:
        med = statistics.median(r.seconds)
        gap = f"{100 * statistics.median(r.shortfall):.2f}%"
        fewer = statistics.mean(r.fewer_tasks)
        proven = f"{r.proven}/{r.runs}" if r.solver == "exact" else ""
        print(f"{r.kind:6} {r.size:>10} {r.solver:8} {med:10.4f} {med / exact:8.2f} "
              f"{r.worse_rules:>5}/{r.runs:<5} {r.better_rules:>6} {fewer:11.1f} {gap:>10} "
              f"{proven:>7}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, smaller sizes")
    ap.add_argument("--ga-factor", type=float, default=1.0,
                    help="GA time budget as a multiple of the exact solver's time")
    ap.add_argument("--exact-limit", type=float, default=60.0,
                    help="time limit of the exact solver per instance, seconds")
    args = ap.parse_args()
    if args.quick:
        sizes = [(10, 10, True, 5), (100, 100, True, 3), (10, 10, False, 5),
                 (100, 100, False, 3), (1000, 1000, False, 1)]
    else:
        sizes = [(10, 10, True, 21), (100, 100, True, 11), (1000, 1000, True, 2),
                 (10, 10, False, 21), (100, 100, False, 11), (1000, 1000, False, 5)]
    run(sizes, args.ga_factor, args.exact_limit)


if __name__ == "__main__":
    main()
