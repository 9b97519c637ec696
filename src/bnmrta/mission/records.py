"""A mission's attempts become training records.

Every attempt a robot made at a task (the evidence when it set off, and whether it succeeded)
is one `bnmrta.learning.records.Record`; `store_records` appends them to each robot's knowledge
base and to the fleet's ``records.sqlite`` in a report folder, where `bnmrta train` reads them.
"""

from __future__ import annotations

from pathlib import Path

from bnmrta.learning.records import Record
from bnmrta.learning.store import append_records
from bnmrta.mission.result import MissionResult


def attempts_to_records(result: MissionResult) -> dict[str, list[Record]]:
    """The mission's attempts as training records, per robot."""
    out: dict[str, list[Record]] = {}
    for a in result.attempts:
        ev = a["evidence"]
        d = ev.get("d")
        out.setdefault(str(a["robot"]), []).append(Record(
            task=str(a["task"]), a=int(ev.get("a", 0)), b=str(ev.get("b", "ST")), c=True,
            d=None if d is None else float(d), e=float(ev["e"]), h=bool(a["success"]),
            skills={str(k): bool(v) for k, v in ev.get("skills", {}).items()}))
    return out


def store_records(result: MissionResult, report_dir: Path) -> int:
    """Append the attempts to each robot's KB and to the fleet's ``records.sqlite``; returns
    how many records the fleet file received."""
    n = 0
    for rid, recs in attempts_to_records(result).items():
        append_records(report_dir / "kb" / f"{rid}.sqlite", recs, source=result.mission.name)
        n += append_records(report_dir / "records.sqlite", recs, source=result.mission.name)
    return n
