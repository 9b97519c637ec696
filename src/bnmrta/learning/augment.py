"""Augmenting few records with the thesis's assumptions and facts (Sec. 10.1), as an explicit step.

The 219 records of Appendix A are too few to train on, so the thesis adds rows it argues must hold:

- Assumption 1: a robot that completed a task at some cost would also have completed it at every
  lower cost, at any battery level. An H=Yes record gives its own row plus one row per lower cost
  bin (representative costs 2, 5, 8, ... s: ``bin * width + 2 width / 3``).
- Assumption 2: a robot that failed at some cost would also fail at every higher cost, at any
  battery level. An H=No record gives its own row plus one row per higher bin (37, 40, 43 s:
  ``bin * width + width / 3``).
  Each row of both assumptions is written at every voltage seen in that task's records
  (duplicates are kept). Only records with C=Yes and known D and H take part; others pass as
  they are.
- Fact 1: a robot without every required skill cannot complete the task at any cost: rows with
  C=Yes, H=No at every cost bin x voltage x combination of skills with at least one missing.
- Fact 2: a task nobody takes is not completed and has no cost: rows with C=No, D unknown,
  H=No for every combination of skills at every voltage.

The thesis does not print how often each row is repeated; the multiplicities that reproduce its
9039 records and its Appendix C exactly are Fact 1 rows twice in the 3-skill tasks and five times
in the 2-skill task (`THESIS`, docs/reproducing.md §4.2). Table B.2 shows one copy only.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

from bnmrta.core.tables import COST_BIN_WIDTH, N_COST_BINS, cost_bin
from bnmrta.learning.records import Record


@dataclass(frozen=True)
class Augmentation:
    """Which of the assumptions and facts to apply, and how many copies of each row.

    `fact1_repeats` maps the number of skills a task needs to the copies of each Fact 1 row
    (tasks not listed take `fact1_default`). `voltages` is "seen" (each task's own distinct
    record voltages) or a fixed list for every task. Fact rows use robot state `a`, `b`.
    """

    assumptions: bool = True
    assumption_repeats: int = 1
    fact1: bool = True
    fact1_repeats: Mapping[int, int] = field(default_factory=dict)
    fact1_default: int = 1
    fact2: bool = True
    fact2_repeats: int = 1
    voltages: Literal["seen"] | tuple[float, ...] = "seen"
    a: int = 0
    b: str = "ST"

    def __post_init__(self) -> None:
        for name in ("assumption_repeats", "fact1_default", "fact2_repeats"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if any(v < 0 for v in self.fact1_repeats.values()):
            raise ValueError("fact1_repeats must be >= 0")
        if self.voltages != "seen" and (isinstance(self.voltages, str) or not self.voltages):
            raise ValueError("voltages must be 'seen' or a non-empty list of volts")

    def fact1_copies(self, n_skills: int) -> int:
        return self.fact1_repeats.get(n_skills, self.fact1_default)


#: The thesis's augmentation: 219 Appendix A records become 9039 (1311, 1233, 1104, 1317, 1197,
#: 1359, 1518 for Tasks 1-7).
THESIS = Augmentation(fact1_repeats={3: 2, 2: 5})

#: Fact 1 alone, once per cost bin at one voltage per battery bin: for records that only ever show
#: capable robots (a campaign's attempts: robots are awarded tasks they have the skills for), the
#: one thing they cannot teach is that a robot lacking a skill fails; the assumptions and Fact 2
#: are left out, and at ~300 rows a task the facts do not outweigh the records.
FACTS = Augmentation(assumptions=False, fact2=False, voltages=(2.5, 3.5, 4.5))

PRESETS: Mapping[str, Augmentation] = {"thesis": THESIS, "facts": FACTS}


def lower_cost(bin_index: int, width: float = COST_BIN_WIDTH) -> float:
    """Assumption 1 and Fact 1's representative cost of a bin (2, 5, 8, ... s)."""
    return bin_index * width + 2.0 * width / 3.0


def higher_cost(bin_index: int, width: float = COST_BIN_WIDTH) -> float:
    """Assumption 2's representative cost of a bin (..., 37, 40, 43 s)."""
    return bin_index * width + width / 3.0


def augment(records: Iterable[Record], tasks: Mapping[str, Sequence[str]],
            spec: Augmentation = THESIS, *, bin_width: float = COST_BIN_WIDTH,
            n_bins: int = N_COST_BINS) -> list[Record]:
    """The records with the assumption and fact rows added, task by task in `tasks` order.

    `tasks` maps each task id to the skills it needs (the facts enumerate them); records of
    tasks not in it are kept unchanged at the end. Costs are binned as Table 6.4 (`bin_width`
    seconds, `n_bins` bins, the last open-ended).

    A success at 7 s (bin 2) implies successes in bins 1 and 0 (Assumption 1):

    >>> s3 = ("driving", "camera", "sensor")
    >>> r = Record(task="T1", c=True, d=7.0, e=3.3, h=True, skills=dict.fromkeys(s3, True))
    >>> rows = augment([r], {"T1": s3}, Augmentation(fact1=False, fact2=False))
    >>> [(x.d, x.e, x.h) for x in rows]
    [(7.0, 3.3, True), (5.0, 3.3, True), (2.0, 3.3, True)]

    The thesis's preset on Appendix A (docs/reproducing.md §4.2):

    >>> from bnmrta.learning.records import read_appendix_a
    >>> a3 = ("driving", "arm", "sensor")
    >>> ch9 = {"T1": s3, "T2": a3, "T3": s3, "T4": a3, "T5": s3, "T6": a3,
    ...        "T7": ("driving", "camera")}
    >>> len(augment(read_appendix_a(), ch9, THESIS))
    9039
    """
    recs = list(records)
    by_task: dict[str, list[Record]] = {t: [] for t in tasks}
    others: list[Record] = []
    for r in recs:
        by_task.get(r.task, others).append(r)
    out: list[Record] = []
    for tid, skills in tasks.items():
        own = by_task[tid]
        if not own:
            continue
        volts = _voltages(own, spec)
        out.extend(_assumption_rows(own, volts, spec, bin_width, n_bins))
        if spec.fact1:
            out.extend(_fact1_rows(tid, tuple(skills), volts, spec, bin_width, n_bins))
        if spec.fact2:
            out.extend(_fact2_rows(tid, tuple(skills), volts, spec))
    return out + others


def _voltages(own: Sequence[Record], spec: Augmentation) -> tuple[float | None, ...]:
    if spec.voltages != "seen":
        return tuple(sorted(spec.voltages, reverse=True))
    seen = sorted({r.e for r in own if r.e is not None}, reverse=True)
    return tuple(seen) if seen else (None,)


def _assumption_rows(own: Sequence[Record], volts: Sequence[float | None], spec: Augmentation,
                     width: float, n_bins: int) -> list[Record]:
    out: list[Record] = []
    for r in own:
        if not spec.assumptions or r.c is not True or r.d is None or r.h is None:
            out.append(r)
            continue
        b = int(cost_bin(r.d, width, n_bins))
        if r.h:
            costs = [r.d] + [lower_cost(x, width) for x in range(b - 1, -1, -1)]
        else:
            costs = [r.d] + [higher_cost(x, width) for x in range(b + 1, n_bins)]
        for v in volts:
            for d in costs:
                row = Record(task=r.task, a=r.a, b=r.b, c=True, d=d, e=v, h=r.h,
                             skills=dict(r.skills))
                out.extend([row] * spec.assumption_repeats)
    return out


def _fact1_rows(tid: str, skills: tuple[str, ...], volts: Sequence[float | None],
                spec: Augmentation, width: float, n_bins: int) -> list[Record]:
    copies = spec.fact1_copies(len(skills))
    combos = [c for c in itertools.product((True, False), repeat=len(skills)) if not all(c)]
    out: list[Record] = []
    for v in volts:
        for b in range(n_bins):
            for combo in combos:
                row = Record(task=tid, a=spec.a, b=spec.b, c=True, d=lower_cost(b, width), e=v,
                             h=False, skills=dict(zip(skills, combo, strict=True)))
                out.extend([row] * copies)
    return out


def _fact2_rows(tid: str, skills: tuple[str, ...], volts: Sequence[float | None],
                spec: Augmentation) -> list[Record]:
    out: list[Record] = []
    for v in volts:
        for combo in itertools.product((True, False), repeat=len(skills)):
            row = Record(task=tid, a=spec.a, b=spec.b, c=False, d=None, e=v, h=False,
                         skills=dict(zip(skills, combo, strict=True)))
            out.extend([row] * spec.fact2_repeats)
    return out
