"""`bnmrta run`: exit codes, live output, the report folder, training records."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest
from rich.console import Console

from bnmrta.cli.run import run_command
from bnmrta.errors import InputError
from bnmrta.learning.store import read_records
from tests.mission.conftest import MISSIONS


def test_run_writes_the_report_and_the_training_records(tmp_path: Path) -> None:
    buf = io.StringIO()
    code = run_command(MISSIONS / "ch8_distributed.yaml", tmp_path / "rep", 0,
                       console=Console(file=buf, width=120))
    assert code == 0
    text = buf.getvalue()
    assert "MRTA process" in text and "0.662591" in text and "mission succeeded" in text
    rep = tmp_path / "rep"
    for name in ("timeline.json", "timeline.csv", "processes.json", "paths.png", "gantt.png",
                 "summary.md", "records.sqlite"):
        assert (rep / name).stat().st_size > 0, name
    events = json.loads((rep / "timeline.json").read_text())
    assert [e["task"] for e in events if e["kind"] == "task_completed"] == [
        "T1", "T2", "T4", "T3", "T5", "T6"]
    rows = list(csv.DictReader(io.StringIO((rep / "timeline.csv").read_text())))
    assert len(rows) == len(events) and rows[0]["kind"]
    procs = json.loads((rep / "processes.json").read_text())
    assert procs[0]["assignments"] == {"T1": ["R3"], "T3": ["R6"]}
    summary = (rep / "summary.md").read_text()
    assert "**success**" in summary and "![paths](paths.png)" in summary
    assert "| R3 | **0.662591** | 0.028283 | T1 |" in summary
    # one training record per attempt: 8 robots took a task (T4, T5 by two each)
    recs = read_records(rep / "records.sqlite")
    assert len(recs) == 8 and all(r.h for r in recs)
    r3 = next(r for r in recs if r.task == "T1")
    assert r3.d == pytest.approx(7.0710678, abs=1e-6) and r3.e == 3.2
    assert r3.skills == {"driving": True, "camera": True}
    assert len(read_records(rep / "kb" / "R3.sqlite")) == 2       # R3 did T1 and T6


def test_a_failed_mission_exits_1(tmp_path: Path) -> None:
    import yaml

    doc = yaml.safe_load((MISSIONS / "ch8_distributed.yaml").read_text())
    # no robot has an arm any more, but Task 9 needs one: it can never be allocated
    doc["robots"] = [r for r in doc["robots"] if "arm" not in r["skills"]]
    doc["tasks"] = [t for t in doc["tasks"] if "arm" not in t["skills"]]
    doc["tasks"].append({"id": "T9", "robots": 1, "skills": ["driving", "arm"],
                         "target": [5, 5], "release": "start"})
    doc["world"] = {"time_limit": 60.0}
    for t in doc["tasks"]:
        if isinstance(t.get("release"), list):
            t["release"] = ["completed:T1", "completed:T2"]
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(doc))
    assert run_command(p, None, 0, console=Console(file=io.StringIO())) == 1


def test_bad_input_raises_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such"):
        run_command(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("robots: []\ntasks: []\n")
    with pytest.raises(InputError):
        run_command(bad)
