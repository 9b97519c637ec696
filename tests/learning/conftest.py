"""Fixtures of the learning tests: the Chapter 9 tasks and the thesis's augmented records."""

from __future__ import annotations

from pathlib import Path

import pytest

from bnmrta.core.domain import Task
from bnmrta.core.tables import thesis_as_run_tables
from bnmrta.learning import THESIS, EMLearner, Record, augment, read_appendix_a

DATA = Path(__file__).resolve().parent / "data"

#: Thesis Table 9.1: targets and skills of the search-and-rescue mission's seven tasks.
CH9 = {
    "T1": (("driving", "camera", "sensor"), (20.0, 35.0)),
    "T2": (("driving", "arm", "sensor"), (20.0, 35.0)),
    "T3": (("driving", "camera", "sensor"), (31.0, 20.0)),
    "T4": (("driving", "arm", "sensor"), (31.0, 20.0)),
    "T5": (("driving", "camera", "sensor"), (45.0, 35.0)),
    "T6": (("driving", "arm", "sensor"), (45.0, 35.0)),
    "T7": (("driving", "camera"), (35.0, 2.0)),
}


def chapter9_tasks() -> list[Task]:
    return [Task(id=t, skills=s, target=p) for t, (s, p) in CH9.items()]


@pytest.fixture(scope="session")
def ch9_tasks() -> list[Task]:
    return chapter9_tasks()


@pytest.fixture(scope="session")
def appendix_records() -> list[Record]:
    return read_appendix_a()


@pytest.fixture(scope="session")
def thesis_records(appendix_records: list[Record], ch9_tasks: list[Task]) -> list[Record]:
    """Appendix A augmented as the thesis did: 9039 records."""
    return augment(appendix_records, {t.id: t.skills for t in ch9_tasks}, THESIS)


@pytest.fixture(scope="session")
def thesis_fit(thesis_records: list[Record], ch9_tasks: list[Task]) -> EMLearner:
    """The thesis's training: from the tables its code ran with, to the -55860 threshold."""
    return EMLearner(thesis_as_run_tables(), until_ll=-55860.0, tol=None,
                     max_iter=100).fit(thesis_records, ch9_tasks)
