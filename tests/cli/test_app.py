"""The `bnmrta` command's outputs: a destination that cannot be written (a folder where a file
is expected, a file where a folder is, a place under a file) is one line naming the option and
the path, exit 2, before any work and with nothing written, for every command with an output."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from bnmrta.cli import app
from tests.conftest import MISSIONS

M = str(MISSIONS / "ch8_distributed.yaml")
APPENDIX = str(Path(__file__).resolve().parents[2] / "src" / "bnmrta" / "data" / "records" /
               "appendix_A.csv")

#: command line (with {out} where the destination goes), the option, and what it expects
COMMANDS = [
    (["run", M, "--report", "{out}"], "--report", "folder"),
    (["world", "--mission", M, "--report", "{out}"], "--report", "folder"),
    (["launch", M, "--report", "{out}"], "--report", "folder"),
    (["train", APPENDIX, "--mission", M, "--out", "{out}"], "--out", "file"),
    (["train", APPENDIX, "--mission", M, "--out", "ok.yaml", "--plot", "{out}"], "--plot",
     "file"),
    (["tables", "expert", "--out", "{out}"], "--out", "file"),
    (["network", M, "--task", "T1", "--robot", "R1", "--out", "{out}"], "--out", "file"),
    (["robot", "--mission", M, "--id", "R1", "--kb", "{out}"], "--kb", "file"),
]


@pytest.mark.parametrize(("args", "option", "expects"), COMMANDS,
                         ids=[f"{c[0][0]} {c[1]}" for c in COMMANDS])
@pytest.mark.parametrize("case", ["wrong kind", "under a file"])
def test_an_unwritable_destination_is_one_line_and_exit_2(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, args: list[str], option: str,
        expects: str, case: str) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "folder.png").mkdir()
    (tmp_path / "file").write_text("mine")
    if case == "under a file":
        out = tmp_path / "file" / "out.png"
        message = f"cannot write under {tmp_path / 'file'}: it is a file, not a folder"
    elif expects == "file":
        out = tmp_path / "folder.png"
        message = "is a folder; give a file name"
    else:
        out = tmp_path / "file"
        message = "is a file, not a folder"
    before = sorted(p.name for p in tmp_path.rglob("*"))
    res = CliRunner().invoke(app, [a.replace("{out}", str(out)) for a in args])
    assert res.exit_code == 2, res.output
    assert res.output.strip().splitlines() == [f"error: {out}: {option}: {message}"]
    assert sorted(p.name for p in tmp_path.rglob("*")) == before
    assert (tmp_path / "file").read_text() == "mine"


@pytest.mark.parametrize("command", [["run", M], ["world", "--mission", M], ["launch", M]])
def test_a_report_folder_holding_a_run_needs_overwrite(tmp_path: Path,
                                                       command: list[str]) -> None:
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "summary.md").write_text("# an earlier run")
    res = CliRunner().invoke(app, [*command, "--report", str(rep)])
    assert res.exit_code == 2
    assert res.output.strip().splitlines() == [
        f"error: {rep}: --report: already holds a run's report; give --overwrite to replace "
        "it, or another folder"]
    assert [p.name for p in tmp_path.rglob("*")] == ["rep", "summary.md"]


def test_a_folder_written_in_place_must_not_hold_a_report(tmp_path: Path) -> None:
    # `launch` gives its world the folder it staged; any other folder with a report is refused
    (tmp_path / "summary.md").write_text("# an earlier run")
    res = CliRunner().invoke(app, ["world", "--mission", M, "--report", str(tmp_path),
                                   "--report-in-place"])
    assert res.exit_code == 2
    assert res.output.strip().splitlines() == [
        f"error: {tmp_path}: --report-in-place: already holds a report"]


@pytest.mark.parametrize("command", [["run", M], ["world", "--mission", M], ["launch", M]])
def test_a_fresh_process_prints_the_one_line_only(tmp_path: Path, command: list[str]) -> None:
    # a library's deprecation notice (FastAPI importing OpenTelemetry) came with it before
    import subprocess
    import sys

    (tmp_path / "f").write_text("x")
    r = subprocess.run([sys.executable, "-m", "bnmrta", *command, "--report",
                        str(tmp_path / "f")], capture_output=True, text=True, check=False,
                       timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.splitlines() == [f"error: {tmp_path / 'f'}: --report: is a file, not a "
                                     "folder"]
