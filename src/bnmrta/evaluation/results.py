"""A campaign's results folder: Parquet part files written as results arrive, compacted at the end.

Layout of `DIR`::

    campaign.json         what the results belong to (a rerun must be the same campaign)
    parts/NNNNNN.attempts.parquet, parts/NNNNNN.missions.parquet
                          one pair per flush, each written atomically, attempts first
    missions.parquet      one row per mission and policy (after compaction)
    attempts.parquet      one row per attempt

A mission's rows count as done once its missions part exists, so a rerun skips exactly those;
an attempts part whose missions part never landed (the run was killed between the two) is
ignored and replaced. Compaction writes the two files atomically and only then removes the
parts; rows read twice (killed in between) are dropped by their key.
"""

from __future__ import annotations

import fcntl
import io
import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from bnmrta.errors import InputError
from bnmrta.evaluation.runs import ATTEMPT_COLUMNS, MISSION_COLUMNS
from bnmrta.io.files import write_atomic

_TYPES: dict[str, pa.DataType] = {
    "seed": pa.int64(), "success": pa.bool_(), "tasks": pa.int64(), "released": pa.int64(),
    "completed": pa.int64(), "end_time": pa.float64(), "makespan": pa.float64(),
    "distance": pa.float64(), "mrta_processes": pa.int64(), "reallocations": pa.int64(),
    "task_failures": pa.int64(), "robot_failures": pa.int64(), "attempts": pa.int64(),
    "events": pa.int64(), "wall_seconds": pa.float64(), "started": pa.float64(),
    "ended": pa.float64(), "predicted": pa.float64(), "p_success": pa.float64(),
    "a": pa.int64(), "d": pa.float64(), "e": pa.float64(), "outcome": pa.bool_(),
    "true_outcome": pa.bool_()}
MISSION_SCHEMA = pa.schema([(c, _TYPES.get(c, pa.string())) for c in MISSION_COLUMNS])
ATTEMPT_SCHEMA = pa.schema([(c, _TYPES.get(c, pa.string())) for c in ATTEMPT_COLUMNS])
#: A mission row's key: one per mission and policy.
KEY = ("cell", "seed", "policy")
ATTEMPT_KEY = (*KEY, "robot", "task", "started")


def _bytes(rows: Sequence[dict[str, Any]], schema: pa.Schema) -> bytes:
    table = pa.Table.from_pylist([{c: r.get(c) for c in schema.names} for r in rows],
                                 schema=schema)
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def _read(paths: Iterable[Path], schema: pa.Schema) -> pa.Table:
    tables = [pq.read_table(p, schema=schema) for p in paths]
    return pa.concat_tables(tables) if tables else schema.empty_table()


def _dedupe(table: pa.Table, key: Sequence[str]) -> pa.Table:
    if table.num_rows == 0:
        return table
    keys = list(zip(*(table.column(k).to_pylist() for k in key), strict=True))
    seen: set[tuple[Any, ...]] = set()
    keep = []
    for i, k in enumerate(keys):
        if k not in seen:
            seen.add(k)
            keep.append(i)
    return table.take(keep) if len(keep) < table.num_rows else table


class ResultStore:
    """The results folder of one campaign (see the module docstring)."""

    def __init__(self, out: Path, fingerprint: str, campaign: dict[str, Any]) -> None:
        self.out = out
        self.parts = out / "parts"
        self.fingerprint = fingerprint
        self.campaign = campaign
        self._missions: list[dict[str, Any]] = []
        self._attempts: list[dict[str, Any]] = []
        self._lock: int | None = None

    # ------------------------------------------------------------------ opening
    def check(self) -> None:
        """Refuse a folder that holds another campaign's results (nothing is written)."""
        meta = self.out / "campaign.json"
        if self.out.exists() and not self.out.is_dir():
            raise InputError(str(self.out), "--out", "is a file; give a folder")
        if meta.exists():
            try:
                have = json.loads(meta.read_text()).get("fingerprint")
            except (OSError, ValueError):
                have = None
            if have != self.fingerprint:
                raise InputError(str(self.out), "--out", "holds the results of another "
                                 "campaign (or another version of this one); give a new "
                                 "folder")
        elif self.out.exists() and any(p.name != ".lock" for p in self.out.iterdir()):
            raise InputError(str(self.out), "--out", "is not empty and holds no campaign")

    def lock(self) -> None:
        """Hold the folder's lock until this process ends (or `unlock`): a second `bnmrta
        evaluate` on the same folder is refused instead of mixing its rows in."""
        self.out.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.out / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise InputError(str(self.out), "--out", "another bnmrta evaluate is running on "
                                                     "this folder") from None
        self._lock = fd

    def unlock(self) -> None:
        fd = self._lock
        if fd is not None:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
            self._lock = None

    def open(self) -> None:
        """Create the folder and its campaign.json; drop attempts parts left without their
        missions part (the folder must be locked)."""
        self.parts.mkdir(parents=True, exist_ok=True)
        meta = self.out / "campaign.json"
        if not meta.exists():
            write_atomic(meta, json.dumps({"fingerprint": self.fingerprint,
                                           "campaign": self.campaign}, indent=1) + "\n")
        for p in self.parts.glob("*.attempts.parquet"):
            if not self._pair(p).exists():
                p.unlink()

    def _pair(self, attempts_part: Path) -> Path:
        return attempts_part.with_name(attempts_part.name.replace(".attempts.", ".missions."))

    # ------------------------------------------------------------------ what is done
    def mission_files(self) -> list[Path]:
        out = sorted(self.parts.glob("*.missions.parquet")) if self.parts.exists() else []
        whole = self.out / "missions.parquet"
        return ([whole] if whole.exists() else []) + out

    def attempt_files(self) -> list[Path]:
        out = [p for p in sorted(self.parts.glob("*.attempts.parquet"))
               if self._pair(p).exists()] if self.parts.exists() else []
        whole = self.out / "attempts.parquet"
        return ([whole] if whole.exists() else []) + out

    def done(self) -> set[tuple[str, int, str]]:
        """(cell, seed, policy) of every mission row stored."""
        files = self.mission_files()
        if not files:
            return set()
        t = pa.concat_tables([pq.read_table(p, columns=list(KEY)) for p in files])
        return {(str(c), int(s), str(p)) for c, s, p in zip(
            *(t.column(k).to_pylist() for k in KEY), strict=True)}

    # ------------------------------------------------------------------ writing
    def add(self, missions: Sequence[dict[str, Any]], attempts: Sequence[dict[str, Any]]
            ) -> None:
        self._missions += missions
        self._attempts += attempts

    @property
    def pending(self) -> int:
        return len(self._missions)

    def flush(self) -> None:
        """Write what arrived since the last flush as one part pair (attempts first)."""
        if not self._missions:
            return
        n = 1 + max((int(p.name.split(".")[0]) for p in self.parts.glob("*.parquet")),
                    default=0)
        stem = f"{n:06d}"
        write_atomic(self.parts / f"{stem}.attempts.parquet",
                     _bytes(self._attempts, ATTEMPT_SCHEMA))
        write_atomic(self.parts / f"{stem}.missions.parquet",
                     _bytes(self._missions, MISSION_SCHEMA))
        self._missions, self._attempts = [], []

    def compact(self) -> tuple[Path, Path]:
        """Merge everything into missions.parquet and attempts.parquet; remove the parts."""
        self.flush()
        parts = sorted(self.parts.glob("*.parquet")) if self.parts.exists() else []
        missions = _dedupe(_read(self.mission_files(), MISSION_SCHEMA), KEY)
        attempts = _dedupe(_read(self.attempt_files(), ATTEMPT_SCHEMA), ATTEMPT_KEY)
        missions = missions.sort_by([("cell", "ascending"), ("seed", "ascending"),
                                     ("policy", "ascending")])
        attempts = attempts.sort_by([("cell", "ascending"), ("seed", "ascending"),
                                     ("policy", "ascending"), ("started", "ascending"),
                                     ("robot", "ascending")])
        out_m, out_a = self.out / "missions.parquet", self.out / "attempts.parquet"
        for path, table in ((out_a, attempts), (out_m, missions)):
            buf = io.BytesIO()
            pq.write_table(table, buf)
            write_atomic(path, buf.getvalue())
        for p in parts:
            p.unlink(missing_ok=True)
        return out_m, out_a
