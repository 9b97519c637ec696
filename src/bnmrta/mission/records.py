"""A mission's attempts become training records.

Every attempt a robot made at a task (the evidence when it set off, and whether it succeeded)
is one `bnmrta.learning.records.Record`; `store_records` appends them to each robot's knowledge
base and writes the fleet's ``records.sqlite`` in a report folder, where `bnmrta train` reads
them. A report folder holds one run (`bnmrta.report.folder`), so its ``records.sqlite`` holds
that run's records only; training on several runs reads several folders
(`bnmrta train REPORT1 REPORT2 ...`, see `records_source`).
"""

from __future__ import annotations

from pathlib import Path

from bnmrta.errors import InputError
from bnmrta.learning.records import Record
from bnmrta.learning.store import append_records
from bnmrta.mission.result import MissionResult

#: The fleet's records in a report folder.
RECORDS_FILE = "records.sqlite"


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
    """Append the attempts to each robot's KB and write them, in one transaction, to the
    report's ``records.sqlite``, which must not exist yet (one run per report folder); returns
    how many records it received."""
    fleet = report_dir / RECORDS_FILE
    if fleet.exists():
        raise InputError(str(fleet), None, "already holds a run's records (one run per report "
                                           "folder)")
    per_robot = attempts_to_records(result)
    for rid, recs in per_robot.items():
        append_records(report_dir / "kb" / f"{rid}.sqlite", recs, source=result.mission.name)
    everyone = [r for recs in per_robot.values() for r in recs]
    return append_records(fleet, everyone, source=result.mission.name)


def records_source(path: str | Path) -> Path | str:
    """What `bnmrta train` reads for `path`: a report folder's ``records.sqlite``, else the
    path itself (a records CSV, a knowledge base, or the name ``appendix-A``).

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     (Path(d) / RECORDS_FILE).touch()
    ...     print(records_source(d).name, records_source("appendix-A"))
    records.sqlite appendix-A
    """
    p = Path(path)
    if not p.is_dir():
        return path if isinstance(path, str) else p
    fleet = p / RECORDS_FILE
    if not fleet.is_file():
        raise InputError(str(p), None, f"a folder, but not a report folder (no {RECORDS_FILE})")
    return fleet
