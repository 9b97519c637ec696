"""Two facts of docs/reproducing.md §4 that the digit-for-digit tests leave implicit: why the
Fact 1 rows must be repeated, and why training must stop at 26 iterations."""

from __future__ import annotations

import numpy as np
import yaml

from bnmrta.core.domain import Task
from bnmrta.core.tables import TableSet, thesis_as_run_tables
from bnmrta.learning import Augmentation, EMLearner, Record, augment

from .conftest import DATA


def _appendix_c_error(ts: TableSet) -> float:
    """The largest distance of P(Yes) in F, G and H from Appendix C as printed."""
    c = yaml.safe_load((DATA / "appendix_c.yaml").read_text())
    errs = [np.abs(ts.f[t][..., 0] - np.array(c["F"][t])).max() for t in c["F"]]
    errs += [np.abs(ts.g[k][..., 0] - np.array(c["G"][k])).max() for k in ("k=2", "k=3")]
    errs.append(np.abs(ts.h["*"][..., 0] - np.array(c["H"])).max())
    return float(max(errs))


def test_one_copy_of_the_fact_1_rows_misses_appendix_c(appendix_records: list[Record],
                                                       ch9_tasks: list[Task]) -> None:
    literal = augment(appendix_records, {t.id: t.skills for t in ch9_tasks}, Augmentation())
    em = EMLearner(thesis_as_run_tables(), max_iter=1, tol=None).fit(literal, ch9_tasks)
    assert 0.3 < _appendix_c_error(em.tables_) < 0.35


def test_the_fixed_point_is_not_tables_10_1_to_10_10(thesis_fit: EMLearner,
                                                     thesis_records: list[Record],
                                                     ch9_tasks: list[Task]) -> None:
    done = EMLearner(thesis_as_run_tables(), max_iter=2000, tol=1e-12).fit(thesis_records,
                                                                           ch9_tasks)
    moved = max(float(np.abs(done.tables_.f[t.id] - thesis_fit.tables_.f[t.id]).max())
                for t in ch9_tasks)
    assert 0.15 < moved < 0.16
