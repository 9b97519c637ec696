"""The records CSV (issue layout), its validation, and the Appendix A converter."""

from __future__ import annotations

from pathlib import Path

import pytest

from bnmrta.errors import InputError
from bnmrta.learning import (
    Record,
    load_records,
    parse_records_csv,
    read_appendix_a,
    read_records_csv,
    records_to_csv,
    write_records_csv,
)

GOOD = """task,A,B,C,D,E,H,driving,camera,sensor
T1,0,ST,Y,5.828,4.1,Y,1,1,1
T1,1,MT,n,,3.2,No,1,0,
T7,,,1,12.5,2.4,0,Y,N,
"""


def test_parse_values_and_unknowns() -> None:
    recs = parse_records_csv(GOOD, "r.csv")
    assert recs[0] == Record(task="T1", a=0, b="ST", c=True, d=5.828, e=4.1, h=True,
                             skills={"driving": True, "camera": True, "sensor": True})
    assert recs[1] == Record(task="T1", a=1, b="MT", c=False, d=None, e=3.2, h=False,
                             skills={"driving": True, "camera": False, "sensor": None})
    assert recs[2].a is None and recs[2].b is None and recs[2].c is True and recs[2].h is False
    assert recs[2].skills == {"driving": True, "camera": False, "sensor": None}


def test_columns_in_any_order_and_blank_lines() -> None:
    text = "H,task,sensor,E,D,C,B,A\n\nY,T3,1,3.3,7,Y,ST,2\n\n"
    (r,) = parse_records_csv(text)
    assert (r.task, r.a, r.b, r.c, r.d, r.e, r.h, dict(r.skills)) == (
        "T3", 2, "ST", True, 7.0, 3.3, True, {"sensor": True})
    assert r.a_state == 2
    assert Record(task="T1", a=7).a_state == 3


def test_round_trip(tmp_path: Path) -> None:
    recs = parse_records_csv(GOOD)
    p = tmp_path / "out.csv"
    write_records_csv(p, recs)
    assert read_records_csv(p) == recs
    assert records_to_csv(recs).splitlines()[0] == "task,A,B,C,D,E,H,driving,camera,sensor"
    assert records_to_csv(recs).splitlines()[2] == "T1,1,MT,N,,3.2,N,1,0,"


@pytest.mark.parametrize(("text", "where", "what"), [
    ("task,A,B,C,D,E,H,arm\nT1,0,ST,Y,3,4,Y,1\nT1,0,ST,maybe,3,4,Y,1\n",
     "line 3, column C", "C must be Y, N, 1, 0 or blank, not 'maybe'"),
    ("task,A,B,C,D,E,H,arm\nT1,0,ST,Y,-2,4,Y,1\n", "line 2, column D", ">= 0, not '-2'"),
    ("task,A,B,C,D,E,H,arm\nT1,0,ST,Y,2,abc,Y,1\n", "line 2, column E", "number or blank"),
    ("task,A,B,C,D,E,H,arm\nT1,0,ST,Y,2,0,Y,1\n", "line 2, column E", "> 0, not '0'"),
    ("task,A,B,C,D,E,H,arm\nT1,1.5,ST,Y,2,3,Y,1\n", "line 2, column A", "count of tasks"),
    ("task,A,B,C,D,E,H,arm\nT1,0,XT,Y,2,3,Y,1\n", "line 2, column B", "ST, MT or blank"),
    ("task,A,B,C,D,E,H,arm\nT1,0,ST,Y,2,3,Y,2\n", "line 2, column arm", "skill 'arm' must be"),
    ("task,A,B,C,D,E,H,arm\n,0,ST,Y,2,3,Y,1\n", "line 2, column task", "must not be blank"),
    ("task,A,B,C,D,E,H,arm\nT1,0,ST,Y,2,3,Y\n", "line 2", "7 cells, the header has 8"),
    ("task,A,B,C,D,H,arm\nT1,0,ST,Y,2,Y,1\n", "line 1", "missing column 'E'"),
    ("task,A,B,C,D,E,H,Arm\n", "line 1, column 8", "neither a node column"),
    ("task,A,B,C,D,E,H,arm,arm\n", "line 1, column 9", "appears twice"),
    ("", None, "empty file"),
])
def test_bad_cells_name_line_and_column(text: str, where: str | None, what: str) -> None:
    with pytest.raises(InputError) as e:
        parse_records_csv(text, "recs.csv")
    assert e.value.source == "recs.csv"
    assert e.value.field == where
    assert what in e.value.message
    assert "\n" not in str(e.value)


def test_bad_file_imports_nothing_and_appendix_layout_is_named(tmp_path: Path) -> None:
    p = tmp_path / "r.csv"
    p.write_text(GOOD + "T1,0,ST,Y,3,4,Y,1,1,X\n")
    with pytest.raises(InputError, match=r"r\.csv: line 5, column sensor"):
        read_records_csv(p)
    with pytest.raises(InputError, match="no such file"):
        read_records_csv(tmp_path / "missing.csv")
    q = tmp_path / "a.csv"
    q.write_text("task,idx,A,B,C,D_s,E_V,H,J,L,N\n1,1,0,ST,Y,5.8,4.1,Y,Y,Y,Y\n")
    with pytest.raises(InputError, match="Appendix A layout"):
        read_records_csv(q)
    assert load_records(q) == [Record(task="T1", a=0, b="ST", c=True, d=5.8, e=4.1, h=True,
                                      skills={"driving": True, "camera": True,
                                              "sensor": True})]


def test_record_validation() -> None:
    with pytest.raises(ValueError, match="B must be"):
        Record(task="T1", b="XX")
    with pytest.raises(ValueError, match="D must be"):
        Record(task="T1", d=float("nan"))
    with pytest.raises(ValueError, match="task id"):
        Record(task="1 2")
    with pytest.raises(TypeError):
        hash(Record(task="T1"))


def test_appendix_a_converter(appendix_records: list[Record]) -> None:
    recs = appendix_records
    assert len(recs) == 219
    per_task = {t: sum(r.task == t for r in recs) for t in (f"T{n}" for n in range(1, 8))}
    assert per_task == {"T1": 33, "T2": 33, "T3": 24, "T4": 27, "T5": 30, "T6": 30, "T7": 42}
    assert recs[0] == Record(task="T1", a=0, b="ST", c=True, d=5.828, e=4.1, h=True,
                             skills={"driving": True, "camera": True, "sensor": True})
    t2 = next(r for r in recs if r.task == "T2")
    assert set(t2.skills) == {"driving", "arm", "sensor"}
    t7 = next(r for r in recs if r.task == "T7")
    assert set(t7.skills) == {"driving", "camera"}
    # awk -F, '$8=="N"' src/bnmrta/data/records/appendix_A.csv | wc -l
    assert sum(r.h is False for r in recs) == 46
    assert load_records("appendix-A") == recs
    assert read_appendix_a(task_format="Task{n}")[0].task == "Task1"


HEAD = "task,A,B,C,D,E,H,arm\n"


@pytest.mark.parametrize(("row", "column", "cell"), [
    ("T1,²,ST,Y,2,3,Y,1", "A", "²"),            # str.isdigit() is true, int() refuses it
    ("T1,١,ST,Y,2,3,Y,1", "A", "١"),            # int() reads Arabic-Indic digits
    ("T1,0,ST,Y,١٢,3,Y,1", "D", "١٢"),          # float() reads them as 12.0
    ("T1,0,ST,Y,2,３,Y,1", "E", "３"),           # a full-width digit
    ("T1,0,ST,Y,2,3²,Y,1", "E", "3²"),
    ("T1,0,ST,Y,1_0,3,Y,1", "D", "1_0"),        # float() reads '1_0' as 10.0
    ("T1,0,ST,Y,nan,3,Y,1", "D", "nan"),
    ("T1,0,ST,Y,infinity,3,Y,1", "D", "infinity"),
    ("T1,0,ſt,Y,2,3,Y,1", "B", "ſt"),             # 'ſt'.upper() == 'ST'
    ("T1,0,ﬆ,Y,2,3,Y,1", "B", "ﬆ"),
])
def test_numbers_are_ascii_decimals(row: str, column: str, cell: str) -> None:
    with pytest.raises(InputError) as e:
        parse_records_csv(HEAD + row + "\n", "recs.csv")
    assert e.value.field == f"line 2, column {column}"
    assert e.value.message.endswith(f"not {cell!r}")


def test_ascii_numbers_still_read() -> None:
    recs = parse_records_csv(HEAD + "T1,12,mt,y,1e1,.5,N,0\nT1, 3 ,ST,Y,+2.50,4.,Y,1\n")
    assert [(r.a, r.b, r.d, r.e) for r in recs] == [(12, "MT", 10.0, 0.5), (3, "ST", 2.5, 4.0)]


def test_a_non_utf8_or_oversized_records_file_is_one_line(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "r.csv"
    p.write_bytes(HEAD.encode() + b"T1,0,ST,Y,2,3,Y,1\nT\xff,0,ST,Y,2,3,Y,1\n")
    with pytest.raises(InputError) as e:
        read_records_csv(p)
    assert str(e.value) == f"{p}: line 3: not UTF-8 text (byte 0xff at offset 40)"
    p.write_text(HEAD + "T1,0,ST,Y,2,3,Y,1\n" * 10)
    monkeypatch.setenv("BNMRTA_MAX_FILE_BYTES", "50")
    with pytest.raises(InputError, match="over the limit of 50; raise it with the environment "
                                         "variable BNMRTA_MAX_FILE_BYTES"):
        read_records_csv(p)
