"""`bnmrta run`: exit codes, live output, the report folder, training records."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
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


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under `folder`, by relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def quiet() -> Console:
    return Console(file=io.StringIO(), width=120)


def test_a_second_run_into_a_report_is_refused_and_overwrite_leaves_one_run(
        tmp_path: Path) -> None:
    rep = tmp_path / "rep"
    assert run_command(MISSIONS / "ch8_distributed.yaml", rep, 0, console=quiet()) == 0
    before = snapshot(rep)
    with pytest.raises(InputError) as e:
        run_command(MISSIONS / "ch8_distributed.yaml", rep, 1, console=quiet())
    assert str(e.value) == (f"{rep}: --report: already holds a run's report; give --overwrite "
                            "to replace it, or another folder")
    assert snapshot(rep) == before
    # with --overwrite the folder holds the second run only: its records, not both runs'
    assert run_command(MISSIONS / "ch8_distributed.yaml", rep, 1, console=quiet(),
                       overwrite=True) == 0
    assert "- Seed 1;" in (rep / "summary.md").read_text()
    assert "- Seed 0;" in before["summary.md"].decode()
    assert len(read_records(rep / "records.sqlite")) == 8
    assert len(read_records(rep / "kb" / "R3.sqlite")) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


@pytest.mark.parametrize(("make", "message"), [
    (lambda p: p.write_text("x"), "is a file, not a folder"),
    (lambda p: (p / "notes.txt").parent.mkdir() or (p / "notes.txt").write_text("mine"),
     "is not empty and holds no report; give a new or empty folder"),
])
def test_a_destination_that_is_not_a_report_folder_is_refused(
        tmp_path: Path, make: object, message: str) -> None:
    rep = tmp_path / "rep"
    make(rep)  # type: ignore[operator]
    before = snapshot(tmp_path)
    for overwrite in (False, True):
        with pytest.raises(InputError) as e:
            run_command(MISSIONS / "ch8_distributed.yaml", rep, 0, console=quiet(),
                        overwrite=overwrite)
        assert str(e.value) == f"{rep}: --report: {message}"
    assert snapshot(tmp_path) == before


def test_a_report_under_a_file_is_refused_before_the_run(tmp_path: Path) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    out = io.StringIO()
    with pytest.raises(InputError) as e:
        run_command(MISSIONS / "ch8_distributed.yaml", blocker / "rep", 0,
                    console=Console(file=out))
    assert str(e.value) == (f"{blocker / 'rep'}: --report: cannot write under {blocker}: it is "
                            "a file, not a folder")
    assert out.getvalue() == "" and sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder")
def test_an_unwritable_parent_is_refused_before_the_run(tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(InputError, match="permission denied"):
            run_command(MISSIONS / "ch8_distributed.yaml", locked / "rep", 0, console=quiet())
    finally:
        locked.chmod(0o700)
    assert list(locked.iterdir()) == []


@pytest.mark.parametrize("failure", [RuntimeError("disk trouble"), KeyboardInterrupt()])
def test_a_run_that_fails_while_writing_leaves_the_previous_report_as_it_was(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, failure: BaseException) -> None:
    import bnmrta.cli.run as run_module

    rep = tmp_path / "rep"
    assert run_command(MISSIONS / "ch8_distributed.yaml", rep, 0, console=quiet()) == 0
    before = snapshot(rep)
    real = run_module.write_report

    def half_then_fail(result: object, out: Path) -> object:
        real(result, out)  # type: ignore[arg-type]
        (out / "summary.md").unlink()   # as if it died before the summary
        raise failure

    monkeypatch.setattr(run_module, "write_report", half_then_fail)
    with pytest.raises(type(failure)):
        run_command(MISSIONS / "ch8_distributed.yaml", rep, 1, console=quiet(), overwrite=True)
    assert snapshot(rep) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]   # no staging folder left


def test_sigkill_mid_run_leaves_the_earlier_report_byte_for_byte(tmp_path: Path) -> None:
    rep = tmp_path / "rep"
    mission = MISSIONS / "ch9_search_and_rescue.yaml"
    assert run_command(mission, rep, 0, console=quiet()) in (0, 1)
    before = snapshot(rep)
    assert {"summary.md", "records.sqlite", "timeline.json"} <= before.keys()
    proc = subprocess.Popen([sys.executable, "-m", "bnmrta", "run", str(mission), "--report",
                             str(rep), "--overwrite", "--seed", "3"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        # mid-run: the staged knowledge bases exist, so the simulation has started
        while not list(tmp_path.glob(".rep.partial-*/kb/*.sqlite")):
            assert proc.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.005)
        assert proc.poll() is None
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert snapshot(rep) == before
    left = list(tmp_path.glob(".rep.partial-*"))
    assert len(left) == 1
    # the next run into the folder removes what the killed one left, and replaces the report
    assert run_command(mission, rep, 3, console=quiet(), overwrite=True) in (0, 1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
    assert snapshot(rep)["timeline.json"] != before["timeline.json"]
