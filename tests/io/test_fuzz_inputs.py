"""Fuzzing every input file (issue 13): whatever the bytes, a loader returns its value or raises
`InputError` naming the file, never anything else; through the CLI that is exit code 2, one
`error:` line on stderr naming the file, no traceback, and no output file written.

What is sampled (hypothesis, derandomized so CI is reproducible, no example database):

* mission files, 200 examples each of three strategies: documents generated field by field
  (plausible robots, tasks and maps, with positions and targets sometimes off the map or in an
  obstacle and teams larger than the team, then up to two values replaced by hostile ones:
  strings of numbers, booleans, inf, nan, 1e308, huge integers, other scripts' digits, nested
  lists); the shipped missions and a small base mission mutated structurally (a value anywhere
  in the tree replaced, a key deleted or added, a list emptied or repeated), written as YAML or
  JSON; and their text mutated byte-wise (characters of YAML's syntax, digits, non-ASCII,
  invalid UTF-8 inserted, deleted or replaced);
* table-set files, 200 structural mutations of the expert set and 150 text mutations;
* rate CSVs (`bnmrta.allocation.problem`), 200 generated tables (each cell mostly what its
  column holds, sometimes hostile: other scripts' digits, '1_0', 'nan', quotes, NUL) and 150
  byte mutations of a printed thesis table;
* records CSVs (`bnmrta.learning.records`), 200 generated the same way, 150 byte mutations;
* the CLI in-process (`typer.testing.CliRunner`), 40 examples each of `allocate` with a
  generated and with a mutated mission, `allocate --rates` with a generated or mutated rate
  table, `tables FILE --out` with a mutated table set, and `train --out --max-iter 1` with
  generated records.

15-25 s on the 2-core build machine (shared).
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bnmrta.core.tables import expert_tables
from bnmrta.errors import InputError
from bnmrta.io.mission_file import load_mission
from bnmrta.io.rates_file import read_rates_file
from bnmrta.io.tables_file import load_tables
from bnmrta.learning.records import read_records_csv

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = ROOT / "missions"
THESIS_RATES = ROOT / "tests" / "fixtures" / "thesis_rates"

FUZZ = settings(max_examples=200, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FEWER = settings(FUZZ, max_examples=150)
CLI = settings(FUZZ, max_examples=40)

_counter = itertools.count()

BASE_MISSION: dict[str, Any] = {
    "name": "fuzz", "cpts": "expert", "seed": 0, "threshold": 0.05,
    "map": {"bounds": [[-30, -30], [30, 30]], "resolution": 1.0,
            "obstacles": [{"min": [5, 5], "max": [17, 8]}]},
    "robots": [
        {"id": "R1", "skills": ["driving", "camera"], "battery": 3.3, "position": [0, -10]},
        {"id": "R2", "type": "MT", "skills": ["driving", "arm"], "battery": 3,
         "position": [0, 10], "speed": 2.0},
    ],
    "tasks": [
        {"id": "T1", "robots": 1, "skills": ["driving", "camera"], "target": [20, 20],
         "priority": "high"},
        {"id": "T2", "robots": 2, "skills": ["driving", "arm"], "target": [-20, 20],
         "deliver_to": [0, 0], "release": "completed:T1", "work_time": 3},
    ],
    "faults": [{"at": 5, "kind": "robot_failure", "robot": "R2"}],
    "world": {"time_limit": 600},
}
SHIPPED = sorted(MISSIONS.glob("*.yaml"))
DOCUMENTS = [BASE_MISSION] + [yaml.safe_load(p.read_text()) for p in SHIPPED]
TEXTS = [yaml.safe_dump(BASE_MISSION, default_flow_style=None)] + [p.read_text()
                                                                   for p in SHIPPED]

HOSTILE: list[Any] = [
    0, 1, -1, 2, 7, 3.3, 0.05, -0.0, 1e308, -1e308, 1e-6, 5e-324, 2**63, 2**64, 10**30,
    math.inf, -math.inf, math.nan, True, False, None, "", " ", "0.05", "3", "yes", "no",
    "all:camera", "all:laser", "all:", "start", "t=5", "t=١٢", "found:T1", "completed:T2",
    "released:T9", "completed:T1", "R1", "R2", "T1", "T2", "driving", "camera", "arm", "laser",
    "ST", "MT", "high", "low", "²", "١٢", "1e3", "expert", "thesis-as-run", "thesis-trained",
    "distributed", "centralized", "decentralized", "robot_failure", "obstacle",
    "skill_degradation", [], {}, [0], [0, 0], [1e308, 0], [math.nan, 1], [[0, 0], [1, 1]],
    [[-30, -30], [30, 30]], {"min": [0, 0], "max": [1, 1]}, {"count": 2}, {"all_with": "arm"},
    ["driving"], [[[]]],
]
hostile = st.one_of(st.sampled_from(HOSTILE), st.integers(-(10**20), 10**20),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6))
coordinate = st.one_of(st.integers(-40, 40), st.floats(-40, 40))
skill_set = st.lists(st.sampled_from(["driving", "camera", "arm", "sensor"]), min_size=1,
                     max_size=3, unique=True)


@st.composite
def generated_mission(draw: st.DrawFn) -> dict[str, Any]:
    """A mission built field by field from plausible values (positions and targets sometimes off
    the map or in an obstacle, teams sometimes larger than the team), then changed in up to two
    places to hostile values."""
    robots = []
    for i in range(draw(st.integers(1, 5))):
        robot: dict[str, Any] = {"id": f"R{i + 1}", "skills": draw(skill_set),
                                 "battery": draw(st.floats(2.0, 5.0)),
                                 "position": [draw(coordinate), draw(coordinate)]}
        for key, value in (("speed", st.floats(0.1, 5)), ("failed", st.booleans()),
                           ("type", st.sampled_from(["ST", "MT"])),
                           ("other_tasks", st.integers(0, 5))):
            if draw(st.booleans()):
                robot[key] = draw(value)
        robots.append(robot)
    tasks = []
    n_tasks = draw(st.integers(1, 4))
    for j in range(n_tasks):
        task: dict[str, Any] = {
            "id": f"T{j + 1}", "skills": draw(skill_set),
            "target": [draw(coordinate), draw(coordinate)],
            "robots": draw(st.one_of(st.integers(1, 4), st.just("all:camera")))}
        if draw(st.booleans()):
            task["deliver_to"] = [draw(coordinate), draw(coordinate)]
        if draw(st.booleans()):
            task["release"] = draw(st.sampled_from(
                ["start", "t=3", *(f"completed:T{k + 1}" for k in range(n_tasks))]))
        if draw(st.booleans()):
            task["priority"] = draw(st.sampled_from(["high", "medium", "low"]))
        tasks.append(task)
    doc: dict[str, Any] = {"cpts": "expert", "robots": robots, "tasks": tasks}
    if draw(st.booleans()):
        lo, span = draw(st.integers(-40, 0)), draw(st.integers(1, 60))
        boxes = []
        for _ in range(draw(st.integers(0, 2))):
            x, y, w, h = (draw(st.integers(-30, 30)), draw(st.integers(-30, 30)),
                          draw(st.integers(1, 10)), draw(st.integers(1, 10)))
            boxes.append({"min": [x, y], "max": [x + w, y + h]})
        doc["map"] = {"bounds": [[lo, lo], [lo + span, lo + span]],
                      "resolution": draw(st.sampled_from([0.5, 1, 2])), "obstacles": boxes}
    for _ in range(draw(st.integers(0, 2))):
        doc = _mutate_once(draw, doc)
    return doc


@st.composite
def mutated(draw: st.DrawFn, documents: list[Any]) -> Any:
    """One of `documents`, changed in one to four places anywhere in its tree."""
    doc = copy.deepcopy(draw(st.sampled_from(documents)))
    for _ in range(draw(st.integers(1, 4))):
        doc = _mutate_once(draw, doc)
    return doc


def _mutate_once(draw: st.DrawFn, doc: Any) -> Any:
    parent: Any = None
    key: Any = None
    node = doc
    while isinstance(node, dict | list) and node and draw(st.integers(0, 3)) > 0:
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        parent, key = node, draw(st.sampled_from(keys))
        node = node[key]
    action = draw(st.sampled_from(["replace", "delete", "add", "empty", "repeat"]))
    if parent is None:
        return draw(hostile) if action == "replace" else doc
    if action == "replace":
        parent[key] = draw(hostile)
    elif action == "delete":
        del parent[key]
    elif action == "add" and isinstance(parent, dict):
        parent[draw(st.sampled_from(["bogus", "id", "robots", "K", "min", "x"]))] = draw(hostile)
    elif action == "add":
        parent.append(draw(hostile))
    elif action == "empty":
        parent[key] = type(node)() if isinstance(node, dict | list) else ""
    elif isinstance(parent, list):
        parent.append(copy.deepcopy(node))
    else:
        parent[key] = [node, node]
    return doc


SYNTAX = [*"[]{}:,-&*!|>'\"#%@` \t\n0123456789.eE+_", "²", "١", "é", "\u2028", "\ufeff",
          "\x00", "\x85", "yes", "~", "<<"]


@st.composite
def mutated_bytes(draw: st.DrawFn, texts: list[str]) -> bytes:
    """One of `texts` with up to eight characters inserted, deleted or replaced, and sometimes
    a byte that is not UTF-8."""
    data = bytearray(draw(st.sampled_from(texts)).encode("utf-8"))
    for _ in range(draw(st.integers(1, 8))):
        at = draw(st.integers(0, len(data)))
        what = draw(st.sampled_from(["insert", "delete", "replace"]))
        piece = draw(st.one_of(st.sampled_from(SYNTAX), st.text(max_size=3))).encode("utf-8")
        if draw(st.integers(0, 9)) == 0:
            piece = bytes([draw(st.integers(0x80, 0xFF))])
        if what == "delete":
            del data[at:at + draw(st.integers(1, 20))]
        elif what == "insert":
            data[at:at] = piece
        else:
            data[at:at + len(piece)] = piece
    return bytes(data)


def as_text(doc: Any, fmt: str) -> bytes:
    """The document as YAML or JSON; values neither can write become their repr."""
    if fmt == "json":
        return json.dumps(doc, default=repr).encode()
    return yaml.safe_dump(doc, default_flow_style=None, allow_unicode=True).encode()


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(autouse=True)
def _quiet() -> Iterator[None]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def write(workdir: Path, data: bytes, suffix: str) -> Path:
    p = workdir / f"in{next(_counter)}{suffix}"
    p.write_bytes(data)
    return p


def loads_or_input_error(load: Callable[[Path], object], path: Path) -> None:
    """The property: a value, or one InputError line that names the file."""
    try:
        load(path)
    except InputError as e:
        assert e.source == str(path), str(e)
        assert "\n" not in str(e) and "\r" not in str(e)
        assert str(e).startswith(f"{path}: ")


# --------------------------------------------------------------------------- mission files
@FUZZ
@given(doc=generated_mission(), fmt=st.sampled_from(["yaml", "json"]))
def test_generated_missions(workdir: Path, doc: dict[str, Any], fmt: str) -> None:
    loads_or_input_error(load_mission, write(workdir, as_text(doc, fmt), f".{fmt}"))


@FUZZ
@given(doc=mutated(DOCUMENTS), fmt=st.sampled_from(["yaml", "json"]))
def test_structurally_mutated_missions(workdir: Path, doc: Any, fmt: str) -> None:
    loads_or_input_error(load_mission, write(workdir, as_text(doc, fmt), f".{fmt}"))


@FUZZ
@given(data=mutated_bytes(TEXTS))
def test_byte_mutated_missions(workdir: Path, data: bytes) -> None:
    loads_or_input_error(load_mission, write(workdir, data, ".yaml"))


def test_the_generators_reach_both_outcomes(workdir: Path) -> None:
    """The sampling is not all rejected (nor all accepted): both branches are exercised."""
    outcomes = set()
    for doc in (BASE_MISSION, {**BASE_MISSION, "seed": -1}):
        try:
            load_mission(write(workdir, as_text(doc, "yaml"), ".yaml"))
            outcomes.add("loaded")
        except InputError:
            outcomes.add("refused")
    assert outcomes == {"loaded", "refused"}


# --------------------------------------------------------------------------- table sets
TABLES = [expert_tables().to_dict()]
TABLE_TEXTS = [yaml.safe_dump(TABLES[0], default_flow_style=None)]


def load_table_file(path: Path) -> object:
    return load_tables(str(path))


@FUZZ
@given(doc=mutated(TABLES), fmt=st.sampled_from(["yaml", "json"]))
def test_structurally_mutated_table_sets(workdir: Path, doc: Any, fmt: str) -> None:
    loads_or_input_error(load_table_file, write(workdir, as_text(doc, fmt), f".{fmt}"))


@FEWER
@given(data=mutated_bytes(TABLE_TEXTS))
def test_byte_mutated_table_sets(workdir: Path, data: bytes) -> None:
    loads_or_input_error(load_table_file, write(workdir, data, ".yaml"))


# --------------------------------------------------------------------------- CSVs
CELLS = ["0.5", "1", "0", ".25", "1e-3", "", " ", "x", "nan", "inf", "-0.1", "1.5", "²", "١٢",
         "0.١", "１", "1_0", "\"0.5\"", "\"a,b\"", "\"", "R1", "T1", "robot", "Y", "N", "ST",
         "MT", "yes", "ſt", "3s", "\x00", "𝟎"]
cell = st.one_of(st.sampled_from(CELLS), st.text(max_size=4))
#: What each column usually holds, with one near miss each (a number in other digits, a
#: letter that upper-cases to ASCII); any cell is sometimes a hostile one instead.
COLUMN_CELLS: dict[str, list[str]] = {
    "robot": ["R1", "R2", "R3"], "T1": ["0.5", "0.9", "0.01", "1", "0", "٠.٥"],
    "T3": ["0.25", "0.7", ".5", "0.5²"], "task": ["T1", "T2"],
    "A": ["0", "1", "2", "5", "", "²"], "B": ["ST", "MT", "st", "", "ſt"],
    "C": ["Y", "N", "1", "0", "yes", "", "ｙ"], "D": ["5.8", "12", "0", "1e1", "", "١٢"],
    "E": ["3.3", "4.1", "2.5", "", "３"], "H": ["Y", "N", "no", ""],
    "driving": ["1", "0", "Y", ""], "camera": ["1", "0", "N", ""],
}


@st.composite
def csv_text(draw: st.DrawFn, header: list[str]) -> bytes:
    """A header (sometimes damaged) and up to five rows of cells, each mostly what its column
    holds and sometimes hostile."""
    head = list(header)
    if draw(st.integers(0, 4)) == 0:
        head[draw(st.integers(0, len(head) - 1))] = draw(cell)
    rows = [",".join(head)]
    for _ in range(draw(st.integers(0, 5))):
        n = len(head) + draw(st.sampled_from([0, 0, 0, 0, -1, 1]))
        cells = []
        for k in range(max(n, 0)):
            usual = COLUMN_CELLS.get(header[min(k, len(header) - 1)], ["0"])
            cells.append(draw(st.one_of(st.sampled_from(usual), st.sampled_from(usual), cell)))
        rows.append(",".join(cells))
    newline = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    return newline.join(rows).encode("utf-8") + newline.encode()


RATE_TEXTS = [(THESIS_RATES / "table_8_13.csv").read_text(),
              (THESIS_RATES / "table_9_3.csv").read_text()]
RECORD_TEXTS = ["task,A,B,C,D,E,H,driving,camera\nT1,0,ST,Y,5.8,4.1,Y,1,1\n"
                "T1,1,MT,N,,3.2,N,1,0\nT2,,,1,12.5,2.4,0,Y,N\n"]


@FUZZ
@given(data=csv_text(["robot", "T1", "T3"]))
def test_generated_rate_tables(workdir: Path, data: bytes) -> None:
    loads_or_input_error(read_rates_file, write(workdir, data, ".csv"))


@FEWER
@given(data=mutated_bytes(RATE_TEXTS))
def test_byte_mutated_rate_tables(workdir: Path, data: bytes) -> None:
    loads_or_input_error(read_rates_file, write(workdir, data, ".csv"))


@FUZZ
@given(data=csv_text(["task", "A", "B", "C", "D", "E", "H", "driving", "camera"]))
def test_generated_records(workdir: Path, data: bytes) -> None:
    loads_or_input_error(read_records_csv, write(workdir, data, ".csv"))


@FEWER
@given(data=mutated_bytes(RECORD_TEXTS))
def test_byte_mutated_records(workdir: Path, data: bytes) -> None:
    loads_or_input_error(read_records_csv, write(workdir, data, ".csv"))


# --------------------------------------------------------------------------- the CLI
def invoke(*args: str) -> tuple[int, str, str]:
    """Run the app in-process; an exception other than a clean exit fails the test."""
    from typer.testing import CliRunner

    from bnmrta.cli import app

    res = CliRunner().invoke(app, list(args))
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise AssertionError(f"{args}: {res.exception!r}") from res.exception
    return res.exit_code, res.stdout, res.stderr


def one_error_line(code: int, out: str, err: str, path: Path) -> None:
    """Exit 0, or exit 2 with exactly one error line naming the file, and no traceback."""
    assert code in (0, 2), (code, out, err)
    assert "Traceback" not in out + err
    if code == 2:
        errors = [line for line in err.splitlines() if line.startswith("error: ")]
        assert len(errors) == 1 and errors[0].startswith(f"error: {path}: "), err
        assert all(line.startswith(("error: ", "warning: ")) for line in err.splitlines()), err
        assert out == ""


def _expert(doc: Any) -> Any:
    """The mission reads its tables from the expert set, so errors name the mission file."""
    if isinstance(doc, dict):
        doc["cpts"] = "expert"
    return doc


@CLI
@given(doc=mutated([BASE_MISSION, DOCUMENTS[1], DOCUMENTS[-1]]).map(_expert))
def test_cli_allocate_with_mutated_missions(workdir: Path, doc: Any) -> None:
    path = write(workdir, as_text(doc, "yaml"), ".yaml")
    one_error_line(*invoke("allocate", str(path)), path)


@CLI
@given(doc=generated_mission().map(_expert))
def test_cli_allocate_with_generated_missions(workdir: Path, doc: Any) -> None:
    path = write(workdir, as_text(doc, "yaml"), ".yaml")
    one_error_line(*invoke("allocate", str(path)), path)


@CLI
@given(data=st.one_of(csv_text(["robot", "T1", "T3"]), mutated_bytes(RATE_TEXTS[:1])))
def test_cli_allocate_with_mutated_rates(workdir: Path, data: bytes) -> None:
    path = write(workdir, data, ".csv")
    one_error_line(*invoke("allocate", str(MISSIONS / "ch8_distributed.yaml"), "--rates",
                           str(path)), path)


@CLI
@given(doc=mutated(TABLES))
def test_cli_tables_writes_nothing_on_bad_input(workdir: Path, doc: Any) -> None:
    path = write(workdir, as_text(doc, "yaml"), ".yaml")
    out = workdir / f"out{next(_counter)}.yaml"
    code, stdout, stderr = invoke("tables", str(path), "--out", str(out))
    one_error_line(code, stdout, stderr, path)
    assert out.exists() == (code == 0)


@CLI
@given(data=csv_text(["task", "A", "B", "C", "D", "E", "H", "driving", "camera"]))
def test_cli_train_writes_nothing_on_bad_input(workdir: Path, data: bytes) -> None:
    mission = workdir / "train-mission.yaml"
    if not mission.exists():
        mission.write_text(yaml.safe_dump({**BASE_MISSION, "faults": []}))
    path = write(workdir, data.replace(b"T1", b"T2") if b"T1,0" in data else data, ".csv")
    out = workdir / f"out{next(_counter)}.yaml"
    code, stdout, stderr = invoke("train", str(path), "--mission", str(mission), "--out",
                                  str(out), "--max-iter", "1")
    one_error_line(code, stdout, stderr, path)
    assert out.exists() == (code == 0)
