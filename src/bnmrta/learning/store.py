"""The knowledge base's record store: one SQLite file, table ``records``.

Every mission bnmrta runs appends its records here (the mission runner of a later issue), and
`bnmrta train` reads them back. The file is in WAL mode so readers never block the writer, and
each `append_records` call is one transaction: a batch is stored whole or not at all.

Schema (version 1, kept in table ``records_meta``, so the file's ``PRAGMA user_version`` stays
free for the rest of a robot's knowledge base)::

    records(id INTEGER PRIMARY KEY, task TEXT NOT NULL, a INTEGER, b TEXT, c INTEGER, d REAL,
            e REAL, h INTEGER, skills TEXT NOT NULL, source TEXT, recorded_at TEXT NOT NULL)

``c`` and ``h`` are 1 (Yes) / 0 (No) / NULL (unknown); ``skills`` is a JSON object mapping each
skill to 1, 0 or null; ``source`` names where the records came from (a mission, a file).
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from bnmrta.errors import InputError
from bnmrta.learning.records import (
    Record,
    is_appendix_a_layout,
    read_appendix_a,
    read_records_csv,
)

SCHEMA_VERSION = 1
SQLITE_MAGIC = b"SQLite format 3\x00"
PARQUET_MAGIC = b"PAR1"
#: The columns of a campaign's attempts.parquet that a record is made of.
ATTEMPT_RECORD_COLUMNS = ("task", "skills_needed", "a", "b", "d", "e", "skills", "outcome")
#: the columns of attempts.parquet that name the mission an attempt belongs to
MISSION_KEY = ("campaign", "cell", "seed")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS records (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    task        TEXT    NOT NULL,
    a           INTEGER CHECK (a IS NULL OR a >= 0),
    b           TEXT    CHECK (b IS NULL OR b IN ('ST', 'MT')),
    c           INTEGER CHECK (c IS NULL OR c IN (0, 1)),
    d           REAL    CHECK (d IS NULL OR d >= 0),
    e           REAL    CHECK (e IS NULL OR e > 0),
    h           INTEGER CHECK (h IS NULL OR h IN (0, 1)),
    skills      TEXT    NOT NULL DEFAULT '{}',
    source      TEXT,
    recorded_at TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE INDEX IF NOT EXISTS records_task ON records(task);
CREATE TABLE IF NOT EXISTS records_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""


def is_knowledge_base(path: str | Path) -> bool:
    """Whether the file is an SQLite database (checked by its header, not its name)."""
    try:
        with open(path, "rb") as f:
            return f.read(len(SQLITE_MAGIC)) == SQLITE_MAGIC
    except OSError:
        return False


@contextmanager
def _connect(path: Path, *, create: bool) -> Iterator[sqlite3.Connection]:
    if not create and not path.exists():
        raise InputError(str(path), None, "no such file")
    if not create and not is_knowledge_base(path):
        raise InputError(str(path), None, "not an SQLite knowledge base")
    try:
        conn = sqlite3.connect(path, timeout=30.0, isolation_level=None)
    except sqlite3.Error as e:
        raise InputError(str(path), None, f"cannot open the knowledge base: {e}") from None
    try:
        yield conn
    except sqlite3.DatabaseError as e:
        raise InputError(str(path), None, f"knowledge base error: {e}") from None
    finally:
        conn.close()


def _ensure_schema(conn: sqlite3.Connection) -> None:
    conn.execute("PRAGMA journal_mode=WAL")
    conn.executescript(_SCHEMA)
    conn.execute("INSERT OR IGNORE INTO records_meta (key, value) VALUES ('schema_version', ?)",
                 (str(SCHEMA_VERSION),))
    version = int(conn.execute("SELECT value FROM records_meta WHERE key = "
                               "'schema_version'").fetchone()[0])
    if version > SCHEMA_VERSION:
        raise sqlite3.DatabaseError(f"records schema version {version} is newer than this "
                                    f"bnmrta's ({SCHEMA_VERSION})")


def _flag(v: bool | None) -> int | None:
    return None if v is None else int(v)


def _row(r: Record, source: str | None) -> tuple[Any, ...]:
    skills = json.dumps({s: _flag(v) for s, v in r.skills.items()}, separators=(",", ":"))
    return (r.task, r.a, r.b, _flag(r.c), r.d, r.e, _flag(r.h), skills, source)


def append_records(db_path: str | Path, records: Iterable[Record],
                   source: str | None = None) -> int:
    """Append records in one transaction (all or none); creates the file. Returns the count.

    >>> import tempfile
    >>> r = Record(task="T1", c=True, d=4.0, e=3.3, h=True, skills={"driving": True})
    >>> with tempfile.TemporaryDirectory() as d:
    ...     kb = Path(d) / "kb.sqlite"
    ...     print(append_records(kb, [r, r], source="example"), count_records(kb),
    ...           read_records(kb) == [r, r], load_records(kb)[0].d)
    2 2 True 4.0
    """
    p = Path(db_path)
    rows = [_row(r, source) for r in records]
    p.parent.mkdir(parents=True, exist_ok=True)
    with _connect(p, create=True) as conn:
        _ensure_schema(conn)
        conn.execute("BEGIN IMMEDIATE")
        try:
            conn.executemany("INSERT INTO records (task, a, b, c, d, e, h, skills, source) "
                             "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", rows)
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        conn.execute("COMMIT")
    return len(rows)


def _bool(v: Any, what: str) -> bool | None:
    if v is None:
        return None
    if v in (0, 1):
        return bool(v)
    raise ValueError(f"{what} must be 0, 1 or NULL, not {v!r}")


def read_records(db_path: str | Path, task: str | None = None) -> list[Record]:
    """All records (of one task, when given), in the order they were appended."""
    p = Path(db_path)
    with _connect(p, create=False) as conn:
        has = conn.execute("SELECT name FROM sqlite_master WHERE type='table' AND "
                           "name='records'").fetchone()
        if has is None:
            raise InputError(str(p), None, "the knowledge base has no records table")
        sql = "SELECT id, task, a, b, c, d, e, h, skills FROM records"
        args: tuple[Any, ...] = ()
        if task is not None:
            sql += " WHERE task = ?"
            args = (task,)
        rows = conn.execute(sql + " ORDER BY id", args).fetchall()
    out: list[Record] = []
    for rid, t, a, b, c, d, e, h, skills in rows:
        try:
            sk = json.loads(skills)
            if not isinstance(sk, dict):
                raise ValueError("skills must be a JSON object")
            out.append(Record(task=t, a=a, b=b, c=_bool(c, "c"),
                              d=None if d is None else float(d),
                              e=None if e is None else float(e), h=_bool(h, "h"),
                              skills={str(s): _bool(v, f"skill {s!r}") for s, v in sk.items()}))
        except (ValueError, TypeError) as err:
            raise InputError(str(p), f"records row id {rid}", str(err)) from None
    return out


def count_records(db_path: str | Path) -> int:
    """How many records the knowledge base holds."""
    p = Path(db_path)
    with _connect(p, create=False) as conn:
        return int(conn.execute("SELECT COUNT(*) FROM records").fetchone()[0])


def import_records_csv(db_path: str | Path, csv_path: str | Path) -> int:
    """Import a records file: the file is validated whole first, so a bad file imports nothing."""
    records = load_records(csv_path)
    return append_records(db_path, records, source=Path(csv_path).name)


def is_parquet(path: str | Path) -> bool:
    """Whether the file is Parquet (by its header)."""
    try:
        with open(path, "rb") as f:
            return f.read(len(PARQUET_MAGIC)) == PARQUET_MAGIC
    except OSError:
        return False


def _attempts(path: Path) -> Any:
    """An attempts.parquet read whole (a `pyarrow.Table`), with the record columns checked."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as e:
        raise InputError(str(path), None, f"cannot read the Parquet file: {e}") from None
    missing = [c for c in ATTEMPT_RECORD_COLUMNS if c not in table.column_names]
    if missing:
        raise InputError(str(path), missing[0], "not a campaign's attempts.parquet (no "
                                                "such column)")
    return table


def _attempt_table(path: Path) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = _attempts(path).select(
        list(ATTEMPT_RECORD_COLUMNS)).to_pylist()
    return rows


def read_attempts_parquet(path: str | Path) -> list[Record]:
    """A campaign's attempts (`bnmrta evaluate`'s attempts.parquet) as training records: the
    evidence when the robot set off (A, B, D, E, J = has the skill) and the outcome, C = Yes."""
    p = Path(path)
    return _attempt_records(p, _attempt_table(p))


def _attempt_records(p: Path, rows: list[dict[str, Any]]) -> list[Record]:
    out: list[Record] = []
    for i, row in enumerate(rows):
        try:
            skills = json.loads(row["skills"] or "{}")
            out.append(Record(task=str(row["task"]), a=row["a"], b=row["b"], c=True,
                              d=row["d"], e=row["e"], h=bool(row["outcome"]),
                              skills={str(k): None if v is None else bool(v)
                                      for k, v in skills.items()}))
        except (ValueError, TypeError) as err:
            raise InputError(str(p), f"row {i}", str(err)) from None
    return out


def attempts_by_mission(path: str | Path) -> list[list[Record]]:
    """A campaign's attempts as training records (`read_attempts_parquet`), one list per
    mission (campaign, cell and seed: every policy's run of a mission together, since they
    share its world), in the order the missions first appear."""
    p = Path(path)
    table = _attempts(p)
    records = _attempt_records(p, table.select(list(ATTEMPT_RECORD_COLUMNS)).to_pylist())
    missing = [c for c in MISSION_KEY if c not in table.column_names]
    if missing:
        raise InputError(str(p), missing[0], "not a campaign's attempts.parquet (no such "
                                             "column: the mission of each attempt is unknown)")
    keys = table.select(list(MISSION_KEY)).to_pylist()
    out: dict[tuple[Any, ...], list[Record]] = {}
    for key, rec in zip(keys, records, strict=True):
        out.setdefault(tuple(key[k] for k in MISSION_KEY), []).append(rec)
    return list(out.values())


def attempt_tasks(path: str | Path) -> dict[str, tuple[str, ...]]:
    """Task id -> the skills it needs, as the campaign's attempts recorded them (a task id
    that needed different skills in different missions is an error naming it)."""
    p = Path(path)
    out: dict[str, tuple[str, ...]] = {}
    for row in _attempt_table(p):
        skills = tuple(json.loads(row["skills_needed"]))
        have = out.setdefault(str(row["task"]), skills)
        if have != skills:
            raise InputError(str(p), f"task {row['task']}", f"needs {list(have)} in one "
                             f"mission and {list(skills)} in another; train per family "
                             "(--mission)")
    return out


def load_records(path: str | Path) -> list[Record]:
    """Records from a knowledge base, a campaign's attempts.parquet, a records CSV, or a CSV
    in the Appendix A layout.

    The name ``appendix-A`` (when no such file exists) is the shipped Appendix A.
    """
    p = Path(path)
    if not p.exists():
        if str(path) == "appendix-A":
            return read_appendix_a()
        raise InputError(str(p), None, "no such file")
    if is_knowledge_base(p):
        return read_records(p)
    if is_parquet(p):
        return read_attempts_parquet(p)
    if is_appendix_a_layout(p):
        return read_appendix_a(p)
    return read_records_csv(p)
