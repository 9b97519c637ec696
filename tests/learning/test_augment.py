"""Sec. 10.1's assumptions and facts: the thesis's 9039 records, row by row where printed."""

from __future__ import annotations

from collections import Counter

from bnmrta.core.domain import Task
from bnmrta.learning import Augmentation, Record, augment

PER_TASK = {"T1": 1311, "T2": 1233, "T3": 1104, "T4": 1317, "T5": 1197, "T6": 1359, "T7": 1518}
SK3 = ("driving", "camera", "sensor")


def skills(tasks: list[Task]) -> dict[str, tuple[str, ...]]:
    return {t.id: t.skills for t in tasks}


def test_thesis_preset_gives_9039_records(thesis_records: list[Record]) -> None:
    assert len(thesis_records) == 9039
    assert Counter(r.task for r in thesis_records) == PER_TASK


def test_multiplicities(thesis_records: list[Record]) -> None:
    fact1 = [r for r in thesis_records if r.c and not all(r.skills.values())]
    fact2 = [r for r in thesis_records if r.c is False]
    assumption = [r for r in thesis_records if r.c and all(r.skills.values())]
    assert len(assumption) == 4428
    assert Counter(r.task for r in fact1) == {**{f"T{n}": 630 for n in range(1, 7)}, "T7": 675}
    assert Counter(r.task for r in fact2) == {**{f"T{n}": 24 for n in range(1, 7)}, "T7": 12}
    assert all(r.d is None and r.h is False for r in fact2)
    # Fact 1: 14 rows per cost bin and voltage in a 3-skill task (7 combinations, twice).
    cell = [r for r in fact1 if r.task == "T1" and r.d == 2.0 and r.e == 4.1]
    assert len(cell) == 14
    assert Counter(tuple(r.skills.values()) for r in cell)[(True, True, False)] == 2
    t7 = [r for r in fact1 if r.task == "T7" and r.d == 44.0 and r.e == 2.4]
    assert len(t7) == 15  # 3 combinations, five times


def test_table_b1_rows(thesis_records: list[Record], appendix_records: list[Record]) -> None:
    """Table B.1: d1 (H=Y, 5.828 s) adds 2 s; d11 (H=N, 35.192 s) adds 37, 40 and 43 s, each at
    the task's three voltages."""
    t1 = [r for r in thesis_records if r.task == "T1"]
    assert [(r.d, r.e, r.h) for r in t1[:6]] == [
        (5.828, 4.1, True), (2.0, 4.1, True), (5.828, 3.2, True), (2.0, 3.2, True),
        (5.828, 2.4, True), (2.0, 2.4, True)]
    d11 = appendix_records[10]
    assert (d11.d, d11.e, d11.h) == (35.192, 4.1, False)
    volts = Augmentation(fact1=False, fact2=False, voltages=(4.1, 3.2, 2.4))
    rows = augment([d11], {"T1": SK3}, volts)
    assert [(r.d, r.e) for r in rows] == [
        (d, v) for v in (4.1, 3.2, 2.4) for d in (35.192, 37.0, 40.0, 43.0)]
    assert all(r.h is False and r.c and r.skills == d11.skills for r in rows)


def test_literal_table_b2_gives_6609(appendix_records: list[Record],
                                     ch9_tasks: list[Task]) -> None:
    """One copy of each Fact 1 row, as Table B.2 shows, gives 6609 rows (reproducing.md §4.2)."""
    assert len(augment(appendix_records, skills(ch9_tasks), Augmentation())) == 6609


def test_switches_and_fixed_voltages(ch9_tasks: list[Task]) -> None:
    r = Record(task="T1", c=True, d=7.0, e=3.3, h=True, skills=dict.fromkeys(SK3, True))
    tasks = {"T1": SK3}
    none = Augmentation(assumptions=False, fact1=False, fact2=False)
    assert augment([r], tasks, none) == [r]
    only = Augmentation(fact1=False, fact2=False, voltages=(2.5, 4.5))
    assert [(x.d, x.e) for x in augment([r], tasks, only)] == [
        (7.0, 4.5), (5.0, 4.5), (2.0, 4.5), (7.0, 2.5), (5.0, 2.5), (2.0, 2.5)]
    facts = augment([r], tasks, Augmentation(assumptions=False, fact1_default=3,
                                             fact2_repeats=2))
    assert len(facts) == 1 + 15 * 7 * 3 + 8 * 2
    unknown_h = Record(task="T1", c=True, d=7.0, e=3.3, h=None)
    other = Record(task="T9", c=True, d=7.0, e=3.3, h=True)
    out = augment([unknown_h, other], tasks, Augmentation(fact1=False, fact2=False))
    assert out == [unknown_h, other]
