"""The knowledge base's record store: WAL, whole-batch transactions, round trips."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from bnmrta.errors import InputError
from bnmrta.learning import Record, append_records, import_records_csv, load_records, read_records
from bnmrta.learning.store import count_records

RECS = [
    Record(task="T1", a=0, b="ST", c=True, d=5.828, e=4.1, h=True,
           skills={"driving": True, "camera": True, "sensor": True}),
    Record(task="T7", a=None, b="MT", c=False, d=None, e=3.2, h=False,
           skills={"driving": True, "camera": None}),
    Record(task="T2", a=3, b=None, c=None, d=0.0, e=None, h=None, skills={}),
]


def test_round_trip_in_wal_mode(tmp_path: Path) -> None:
    db = tmp_path / "kb" / "robot.sqlite"
    assert append_records(db, RECS[:2], source="mission-1") == 2
    assert append_records(db, RECS[2:]) == 1
    assert read_records(db) == RECS
    assert read_records(db, task="T7") == [RECS[1]]
    assert count_records(db) == 3
    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        sources = [r[0] for r in conn.execute("SELECT source FROM records ORDER BY id")]
    assert sources == ["mission-1", "mission-1", None]
    assert load_records(db) == RECS  # detected by its header, whatever the name


def test_a_failing_batch_stores_nothing(tmp_path: Path) -> None:
    db = tmp_path / "kb.db"
    append_records(db, RECS[:1])

    def batch() -> object:
        yield RECS[1]
        raise RuntimeError("the producer failed half-way")

    with pytest.raises(RuntimeError):
        append_records(db, batch())  # type: ignore[arg-type]
    assert read_records(db) == RECS[:1]
    broken = Record(task="T1")
    object.__setattr__(broken, "b", "XX")  # slips past Record's checks; the schema rejects it
    with pytest.raises(InputError, match="knowledge base error: CHECK constraint failed"):
        append_records(db, [RECS[1], RECS[2], broken])
    assert count_records(db) == 1


def test_bad_csv_imports_nothing(tmp_path: Path) -> None:
    db = tmp_path / "kb.db"
    good = tmp_path / "good.csv"
    good.write_text("task,A,B,C,D,E,H,driving\nT1,0,ST,Y,3,4,Y,1\nT1,0,ST,Y,6,4,N,1\n")
    bad = tmp_path / "bad.csv"
    bad.write_text("task,A,B,C,D,E,H,driving\nT1,0,ST,Y,3,4,Y,1\nT1,0,ST,Y,6,4,N,yes please\n")
    assert import_records_csv(db, good) == 2
    with pytest.raises(InputError, match=r"bad\.csv: line 3, column driving"):
        import_records_csv(db, bad)
    assert count_records(db) == 2


def test_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        read_records(tmp_path / "none.db")
    text = tmp_path / "notes.db"
    text.write_text("hello")
    with pytest.raises(InputError, match="not an SQLite knowledge base"):
        read_records(text)
    other = tmp_path / "other.db"
    with sqlite3.connect(other) as conn:
        conn.execute("CREATE TABLE attempts (x)")
    with pytest.raises(InputError, match="no records table"):
        read_records(other)
    db = tmp_path / "kb.db"
    append_records(db, RECS[:1])
    with sqlite3.connect(db) as conn:
        conn.execute("UPDATE records SET skills = '[1]'")
    with pytest.raises(InputError, match="records row id 1: skills must be a JSON object"):
        read_records(db)


def test_shares_a_file_with_other_tables(tmp_path: Path) -> None:
    """A robot's knowledge base holds other tables and may use user_version itself."""
    db = tmp_path / "robot.sqlite"
    with sqlite3.connect(db) as conn:
        conn.execute("CREATE TABLE attempts (robot TEXT)")
        conn.execute("PRAGMA user_version=7")
    append_records(db, RECS)
    assert read_records(db) == RECS
    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == 7
        conn.execute("UPDATE records_meta SET value = '2' WHERE key = 'schema_version'")
    with pytest.raises(InputError, match="schema version 2 is newer"):
        append_records(db, RECS)
    csv_file = tmp_path / "records.csv"
    csv_file.write_text("task,A,B,C,D,E,H\n")
    with pytest.raises(InputError, match="knowledge base error"):
        append_records(csv_file, RECS)


def test_attempts_by_mission_keeps_a_missions_runs_together_and_needs_the_mission_columns(
        tmp_path: Path) -> None:
    import pandas as pd

    from bnmrta.learning.store import attempts_by_mission

    row = {"task": "T1", "skills_needed": '["driving"]', "a": 0, "b": "ST", "d": 2.0,
           "e": 3.5, "skills": '{"driving": true}', "outcome": True}
    rows = [{**row, "campaign": "c", "cell": cell, "seed": seed, "outcome": ok}
            for cell, seed, ok in (("x", 1, True), ("x", 2, False), ("y", 1, True),
                                   ("x", 1, False))]
    pd.DataFrame(rows).to_parquet(tmp_path / "a.parquet")
    got = attempts_by_mission(tmp_path / "a.parquet")
    assert [[r.h for r in m] for m in got] == [[True, False], [False], [True]]
    pd.DataFrame([row]).to_parquet(tmp_path / "b.parquet")
    with pytest.raises(InputError) as e:
        attempts_by_mission(tmp_path / "b.parquet")
    assert str(e.value) == f"{tmp_path / 'b.parquet'}: campaign: not a campaign's " \
                           "attempts.parquet (no such column: the mission of each attempt is " \
                           "unknown)"
