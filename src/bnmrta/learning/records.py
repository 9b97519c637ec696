"""Mission records: what one robot did with one task, the data the tables learn from.

A record holds the observed nodes of one task network (thesis Sec. 6.5, Appendix A): A (the
robot's tasks in other missions), B (ST or MT), C (did it take the task), D (its cost in seconds),
E (its battery in volts), H (did it succeed) and, per skill, whether the robot has it (J, L, N...).
Any of them may be unknown (``None``); D is unknown when no robot took the task. The hidden nodes
F, G and the skill conditions are never recorded: EM infers them (`bnmrta.learning.em`).

Records file (CSV, UTF-8), one row per record::

    task,A,B,C,D,E,H,driving,camera,sensor
    T1,0,ST,Y,5.828,4.1,Y,1,1,1
    T1,0,ST,N,,4.1,N,1,0,1

``task`` is a task id of the mission; A a count (0, 1, 2, ...); B ``ST`` or ``MT``; C and H
``Y``/``N`` (also ``Yes``/``No`` or ``1``/``0``, any case); D seconds; E volts; each skill column
``1`` (has it) or ``0`` (lacks it), also ``Y``/``N``. A blank cell is unknown. Numbers are in
ASCII digits: ``²`` or ``١٢`` are refused, though Python's int() or float() may read them. Columns
may come in any order; every column after the seven node columns names a skill. A file with any
bad cell is rejected whole, with an error naming its line and column.

The thesis's own Appendix A uses another layout (``task,idx,A,B,C,D_s,E_V,H,J,L,N`` with task
numbers and the skills J, L, N meaning different skills per task); `read_appendix_a` converts it.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from bnmrta.core.numbers import parse_decimal, parse_whole
from bnmrta.errors import InputError
from bnmrta.io.files import read_text, write_atomic

NODE_COLUMNS: tuple[str, ...] = ("task", "A", "B", "C", "D", "E", "H")
APPENDIX_A_COLUMNS: tuple[str, ...] = ("task", "idx", "A", "B", "C", "D_s", "E_V", "H", "J", "L",
                                       "N")

#: The skills that Appendix A's columns J, L, N stand for, per thesis task number (Table 9.1).
APPENDIX_A_SKILLS: Mapping[int, tuple[str, ...]] = {
    1: ("driving", "camera", "sensor"),
    2: ("driving", "arm", "sensor"),
    3: ("driving", "camera", "sensor"),
    4: ("driving", "arm", "sensor"),
    5: ("driving", "camera", "sensor"),
    6: ("driving", "arm", "sensor"),
    7: ("driving", "camera"),
}

_TASK_ID = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")
_SKILL = re.compile(r"^[a-z][a-z0-9_\-]*$")
_YES = {"y", "yes", "1", "true"}
_NO = {"n", "no", "0", "false"}


@dataclass(frozen=True, eq=True)
class Record:
    """The observed nodes of one robot-task episode; ``None`` is unknown.

    `skills` maps a skill name to True (the robot has it), False (it lacks it) or None (unknown);
    a skill the task needs that is not in the mapping is unknown too.
    """

    task: str
    a: int | None = 0
    b: str | None = "ST"
    c: bool | None = True
    d: float | None = None
    e: float | None = None
    h: bool | None = None
    skills: Mapping[str, bool | None] = field(default_factory=dict)

    __hash__ = None  # type: ignore[assignment]  # holds a mapping; compare, don't hash

    def __post_init__(self) -> None:
        if not isinstance(self.task, str) or not _TASK_ID.match(self.task):
            raise ValueError(f"task id {self.task!r} is not an identifier")
        if self.a is not None and (isinstance(self.a, bool) or not isinstance(self.a, int)
                                   or self.a < 0):
            raise ValueError(f"A must be a count of tasks (0, 1, 2, ...), not {self.a!r}")
        if self.b is not None and self.b not in ("ST", "MT"):
            raise ValueError(f"B must be 'ST' or 'MT', not {self.b!r}")
        if self.d is not None and not (math.isfinite(self.d) and self.d >= 0.0):
            raise ValueError(f"D must be a cost in seconds >= 0, not {self.d!r}")
        if self.e is not None and not (math.isfinite(self.e) and self.e > 0.0):
            raise ValueError(f"E must be a battery level in volts > 0, not {self.e!r}")
        for s in self.skills:
            if not _SKILL.match(s):
                raise ValueError(f"skill name {s!r} is not lower-case letters, digits, _ or -")

    @property
    def a_state(self) -> int | None:
        """Node A's state index: 0, 1, 2 or 'more than 2' (3)."""
        return None if self.a is None else min(self.a, 3)


# --------------------------------------------------------------------------- cell parsing
class _CellError(ValueError):
    pass


def _yes_no(value: str, what: str) -> bool | None:
    v = value.strip().lower() if value.isascii() else value  # 'ﬆ'.upper() is 'ST'
    if not v.strip():
        return None
    if v in _YES:
        return True
    if v in _NO:
        return False
    raise _CellError(f"{what} must be Y, N, 1, 0 or blank, not {value.strip()!r}")


def _number(value: str, what: str, *, positive: bool) -> float | None:
    v = value.strip()
    if not v:
        return None
    try:
        x = parse_decimal(v)
    except ValueError:
        raise _CellError(f"{what} must be a number or blank, not {v!r}") from None
    if not math.isfinite(x) or x < 0.0 or (positive and x == 0.0):
        bound = "> 0" if positive else ">= 0"
        raise _CellError(f"{what} must be a finite number {bound}, not {v!r}")
    return x


def _count(value: str) -> int | None:
    v = value.strip()
    if not v:
        return None
    try:
        return parse_whole(v)  # str.isdigit() would pass '²', which int() then refuses
    except ValueError:
        raise _CellError(f"A must be a count of tasks (0, 1, 2, ...) or blank, "
                         f"not {v!r}") from None


def _robot_type(value: str) -> str | None:
    v = value.strip().upper() if value.isascii() else value  # 'ſt'.upper() is 'ST'
    if not v.strip():
        return None
    if v not in ("ST", "MT"):
        raise _CellError(f"B must be ST, MT or blank, not {value.strip()!r}")
    return v


def _task_id(value: str) -> str:
    v = value.strip()
    if not v:
        raise _CellError("task must not be blank")
    if not _TASK_ID.match(v):
        raise _CellError(f"task id {v!r} is not an identifier")
    return v


# --------------------------------------------------------------------------- reading
def _open_text(path: Path) -> str:
    """UTF-8 (a byte-order mark allowed), bounded in size; any problem an `InputError`."""
    return read_text(path, encoding="utf-8-sig")


def _rows(text: str, source: str) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """Header and (line number, cells) of every non-blank row."""
    reader = csv.reader(io.StringIO(text))
    header: list[str] | None = None
    rows: list[tuple[int, list[str]]] = []
    try:
        for cells in reader:
            if not any(c.strip() for c in cells):
                continue
            if header is None:
                header = [c.strip() for c in cells]
                continue
            rows.append((reader.line_num, cells))
    except csv.Error as e:
        raise InputError(source, f"line {reader.line_num}", f"not valid CSV: {e}") from None
    if header is None:
        raise InputError(source, None, "empty file: expected a header line "
                                       f"{','.join(NODE_COLUMNS)},<skills>")
    return header, rows


def read_records_csv(path: str | Path) -> list[Record]:
    """Read a records file in the issue layout; any bad cell rejects the whole file."""
    p = Path(path)
    source = str(p)
    header, rows = _rows(_open_text(p), source)
    return _parse_records(header, rows, source)


def parse_records_csv(text: str, source: str = "<records>") -> list[Record]:
    """As `read_records_csv`, from text (e.g. an upload); `source` names it in errors."""
    header, rows = _rows(text, source)
    return _parse_records(header, rows, source)


def _parse_records(header: list[str], rows: list[tuple[int, list[str]]],
                   source: str) -> list[Record]:
    if tuple(header[:len(APPENDIX_A_COLUMNS)]) == APPENDIX_A_COLUMNS:
        raise InputError(source, "line 1", "this is the thesis's Appendix A layout "
                                           "(task,idx,...,J,L,N); read it with read_appendix_a "
                                           "or load_records")
    seen: dict[str, int] = {}
    for i, name in enumerate(header):
        if name in seen:
            raise InputError(source, f"line 1, column {i + 1}", f"column {name!r} appears twice")
        seen[name] = i
    for name in NODE_COLUMNS:
        if name not in seen:
            raise InputError(source, "line 1", f"missing column {name!r} (the header must name "
                                               f"{','.join(NODE_COLUMNS)} and then the skills)")
    skills: list[str] = []
    for i, name in enumerate(header):
        if name in NODE_COLUMNS:
            continue
        if not _SKILL.match(name):
            raise InputError(source, f"line 1, column {i + 1}",
                             f"{name!r} is neither a node column ({','.join(NODE_COLUMNS)}) nor "
                             "a skill name (lower-case letters, digits, _ or -)")
        skills.append(name)
    col = seen
    out: list[Record] = []
    for line, cells in rows:
        if len(cells) != len(header):
            raise InputError(source, f"line {line}",
                             f"{len(cells)} cells, the header has {len(header)} columns")
        name = "task"
        try:
            task = _task_id(cells[col["task"]])
            name = "A"
            a = _count(cells[col["A"]])
            name = "B"
            b = _robot_type(cells[col["B"]])
            name = "C"
            c = _yes_no(cells[col["C"]], "C")
            name = "D"
            d = _number(cells[col["D"]], "D (seconds)", positive=False)
            name = "E"
            e = _number(cells[col["E"]], "E (volts)", positive=True)
            name = "H"
            h = _yes_no(cells[col["H"]], "H")
            sk: dict[str, bool | None] = {}
            for s in skills:
                name = s
                sk[s] = _yes_no(cells[col[s]], f"skill {s!r}")
        except _CellError as err:
            raise InputError(source, f"line {line}, column {name}", str(err)) from None
        out.append(Record(task=task, a=a, b=b, c=c, d=d, e=e, h=h, skills=sk))
    return out


# --------------------------------------------------------------------------- writing
def _fmt_bool(v: bool | None, yes: str, no: str) -> str:
    return "" if v is None else (yes if v else no)


def _fmt_num(v: float | int | None) -> str:
    return "" if v is None else repr(v) if isinstance(v, float) else str(v)


def records_to_csv(records: Iterable[Record], skills: Sequence[str] | None = None) -> str:
    """The records file text; skill columns in first-seen order unless `skills` is given."""
    recs = list(records)
    if skills is None:
        skills = list(dict.fromkeys(s for r in recs for s in r.skills))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*NODE_COLUMNS, *skills])
    for r in recs:
        w.writerow([r.task, _fmt_num(r.a), r.b or "", _fmt_bool(r.c, "Y", "N"), _fmt_num(r.d),
                    _fmt_num(r.e), _fmt_bool(r.h, "Y", "N"),
                    *(_fmt_bool(r.skills.get(s), "1", "0") for s in skills)])
    return buf.getvalue()


def write_records_csv(path: str | Path, records: Iterable[Record],
                      skills: Sequence[str] | None = None) -> None:
    """Write a records file atomically (never a half-written file)."""
    write_atomic(path, records_to_csv(records, skills))


# --------------------------------------------------------------------------- Appendix A
def read_appendix_a(path: str | Path | None = None, *, task_format: str = "T{n}",
                    skills: Mapping[int, Sequence[str]] = APPENDIX_A_SKILLS) -> list[Record]:
    """Records in the thesis's Appendix A layout (the shipped 219 records when `path` is None).

    Task number n becomes the id ``task_format.format(n=n)``; columns J, L, N become the skills
    `skills[n]` in that order (an empty cell is a skill the task does not need).
    """
    if path is None:
        res = resources.files("bnmrta") / "data" / "records" / "appendix_A.csv"
        with resources.as_file(res) as p:
            return _read_appendix(Path(p), task_format, skills)
    return _read_appendix(Path(path), task_format, skills)


def _read_appendix(p: Path, task_format: str,
                   skills: Mapping[int, Sequence[str]]) -> list[Record]:
    source = str(p)
    header, rows = _rows(_open_text(p), source)
    if tuple(header) != APPENDIX_A_COLUMNS:
        raise InputError(source, "line 1", f"expected the Appendix A header "
                                           f"{','.join(APPENDIX_A_COLUMNS)}")
    out: list[Record] = []
    for line, cells in rows:
        if len(cells) != len(header):
            raise InputError(source, f"line {line}",
                             f"{len(cells)} cells, the header has {len(header)} columns")
        cell = dict(zip(header, cells, strict=True))
        name = "task"
        try:
            t = cell["task"].strip()
            n = parse_whole(t) if t.isascii() and t.isdigit() else -1
            if n not in skills:
                raise _CellError(f"task must be one of {sorted(skills)}, not {t!r}")
            name = "A"
            a = _count(cell["A"])
            name = "B"
            b = _robot_type(cell["B"])
            name = "C"
            c = _yes_no(cell["C"], "C")
            name = "D_s"
            d = _number(cell["D_s"], "D (seconds)", positive=False)
            name = "E_V"
            e = _number(cell["E_V"], "E (volts)", positive=True)
            name = "H"
            h = _yes_no(cell["H"], "H")
            sk: dict[str, bool | None] = {}
            for column, skill in zip(("J", "L", "N"), skills[n], strict=False):
                name = column
                sk[skill] = _yes_no(cell[column], f"skill {column} ({skill})")
        except _CellError as err:
            raise InputError(source, f"line {line}, column {name}", str(err)) from None
        out.append(Record(task=task_format.format(n=n), a=a, b=b, c=c, d=d, e=e, h=h, skills=sk))
    return out


def is_appendix_a_layout(path: str | Path) -> bool:
    """Whether a CSV file's header is the thesis's Appendix A layout."""
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            first = f.readline(4096)  # a header, not a whole one-line file
    except (OSError, UnicodeDecodeError):
        return False
    return tuple(c.strip() for c in first.strip().split(",")) == APPENDIX_A_COLUMNS
