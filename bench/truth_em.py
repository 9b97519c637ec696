"""EM consistency at scale: records of the truth world's mechanism, EM, and how close it gets.

    python bench/truth_em.py                 # 400,000 records per task for F, 600,000 for H
    python bench/truth_em.py --n 100000      # fewer

The larger run of tests/learning/test_truth_consistency.py (same truth tables, same records
generator `bnmrta.world.truth.draw_record`, same identifiable set-ups: F per task with the rest
fixed, H with F, G and K fixed). For each learned entry it prints the error against the truth
in standard errors (F: binomial per (D, E) cell; H: observed information), the largest absolute
error, and the wall time of drawing the records and of EM. A consistent learner's errors in
standard errors look like draws of a standard normal (|z| above 4 about once in 16,000) and its
absolute errors shrink as 1 / sqrt(n).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.learning.test_truth_consistency import (
    TASKS,
    observed_information,
    p_h_given_f,
    records,
    truth_tables,
)

from bnmrta.core.tables import battery_bin, cost_bin
from bnmrta.learning.em import EMLearner, Sharing


def f_run(n: int) -> None:
    truth = truth_tables()
    t0 = time.perf_counter()
    recs = records(truth, n, seed=11)
    t1 = time.perf_counter()
    init = truth.with_tables(f={"*": truth.f["*"], "T1": truth.f["*"], "T2": truth.f["*"]})
    em = EMLearner(init, sharing=Sharing(f="task", g="fixed", h="fixed"), tol=1e-10,
                   max_iter=1000).fit(recs, TASKS)
    t2 = time.perf_counter()
    z, err = [], []
    for tid in TASKS:
        a, b = p_h_given_f(truth, tid)
        mine = [r for r in recs if r.task == tid]
        d = cost_bin(np.array([r.d for r in mine]), truth.cost_bin_width, truth.n_cost_bins)
        e = battery_bin(np.array([r.e for r in mine]), truth.battery_edges)
        for i, j in itertools.product(range(truth.n_cost_bins), range(truth.n_battery_bins)):
            n_cell = int(((d == i) & (e == j)).sum())
            want = float(truth.f[tid][i, j, 0])
            p = b + want * (a - b)
            se = float(np.sqrt(p * (1 - p) / n_cell)) / (a - b)
            got = float(em.tables_.f[tid][i, j, 0])
            z.append((got - want) / se)
            err.append(abs(got - want))
    za = np.abs(np.array(z))
    print(f"F per task: {len(recs):,} records ({n:,} per task, {len(z)} cells), "
          f"records {t1 - t0:.1f} s, EM {t2 - t1:.1f} s ({em.n_iter_} iterations)")
    print(f"  |error| / SE: median {np.median(za):.2f}, max {za.max():.2f}; "
          f"cells beyond 3 SE: {(za > 3).sum()} (a standard normal: {len(z) * 0.0027:.2f})")
    print(f"  max |error| {max(err):.4f}, mean |error| {np.mean(err):.4f}")


def h_run(n: int) -> None:
    truth = truth_tables()
    t0 = time.perf_counter()
    recs = records(truth, n // 2, seed=12, p_lack=0.25)
    t1 = time.perf_counter()
    start = truth.h["*"].copy()
    start[0, :, :, 0] = [[0.6, 0.2], [0.2, 0.1]]
    start[0, :, :, 1] = 1.0 - start[0, :, :, 0]
    em = EMLearner(truth.with_tables(h={"*": start}),
                   sharing=Sharing(f="fixed", g="fixed", h="all"), tol=1e-12,
                   max_iter=5000).fit(recs, TASKS)
    t2 = time.perf_counter()
    want = truth.h["*"][0, :, :, 0].ravel()
    got = em.tables_.h["*"][0, :, :, 0].ravel()
    se = np.sqrt(np.diag(np.linalg.inv(observed_information(truth, recs))))
    print(f"H (shared): {len(recs):,} records, records {t1 - t0:.1f} s, EM {t2 - t1:.1f} s "
          f"({em.n_iter_} iterations)")
    for name, g, w, s in zip(("FG=YY", "FG=YN", "FG=NY", "FG=NN"), got, want, se,
                             strict=True):
        print(f"  P(H=Yes | C=Yes, {name}): learned {g:.5f}, truth {w:.5f}, "
              f"SE {s:.5f}, error {(g - w) / s:+.2f} SE")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=400_000, help="records per task for F")
    ap.add_argument("--n-h", type=int, default=600_000, help="records in all for H")
    args = ap.parse_args()
    f_run(args.n)
    h_run(args.n_h)


if __name__ == "__main__":
    main()
