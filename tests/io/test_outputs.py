"""`bnmrta.io.outputs`: destinations checked before any work; folders staged beside their
destination and moved into place whole."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import bnmrta.io.outputs as outputs
from bnmrta.errors import InputError
from bnmrta.io.outputs import (
    DestinationTaken,
    check_output_file,
    check_output_folder,
    clean_leftovers,
    staged_folder,
)


def names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_checks_name_the_option_and_the_path(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    (tmp_path / "d").mkdir()
    cases = [(check_output_file, tmp_path / "d", "is a folder; give a file name"),
             (check_output_folder, tmp_path / "f", "is a file, not a folder"),
             (check_output_file, tmp_path / "f" / "a" / "b.yaml",
              f"cannot write under {tmp_path / 'f'}: it is a file, not a folder"),
             (check_output_folder, tmp_path / "f" / "rep",
              f"cannot write under {tmp_path / 'f'}: it is a file, not a folder"),
             (check_output_folder, Path("/"), "cannot be the root of the file system")]
    for check, path, message in cases:
        with pytest.raises(InputError) as e:
            check(path, "--opt")
        assert str(e.value) == f"{path}: --opt: {message}"
    check_output_file(tmp_path / "new" / "deeper" / "x.yaml", "--out")
    check_output_folder(tmp_path / "d", "--report")
    assert names(tmp_path) == ["d", "f"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder")
def test_an_unwritable_folder_is_refused(tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        for check in (check_output_file, check_output_folder):
            with pytest.raises(InputError, match="permission denied"):
                check(locked / "x", "--out")
        with pytest.raises(InputError, match="permission denied"):
            check_output_folder(locked, "--report")
    finally:
        locked.chmod(0o700)


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two renames"])
def test_a_folder_is_replaced_whole_or_not_at_all(tmp_path: Path, exchange: bool,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    if not exchange:
        monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
    dest = tmp_path / "out"
    dest.mkdir()
    (dest / "old.txt").write_text("old")
    with pytest.raises(RuntimeError), staged_folder(dest, replace=True) as stage:
        (stage / "new.txt").write_text("new")
        raise RuntimeError("the run failed")
    assert names(tmp_path) == ["out"] and names(dest) == ["old.txt"]
    with staged_folder(dest, replace=True) as stage:
        (stage / "sub").mkdir()
        (stage / "sub" / "new.txt").write_text("new")
        assert names(dest) == ["old.txt"]     # untouched until the body is done
    assert names(tmp_path) == ["out"] and names(dest) == ["sub"]
    assert (dest / "sub" / "new.txt").read_text() == "new"
    assert oct((dest / "sub").stat().st_mode & 0o777) == oct(dest.stat().st_mode & 0o777)


def test_a_destination_filled_meanwhile_is_not_replaced(tmp_path: Path) -> None:
    dest = tmp_path / "deep" / "out"
    with pytest.raises(DestinationTaken), staged_folder(dest, replace=False) as stage:
        assert stage.parent == tmp_path              # staged in the nearest existing folder
        (stage / "mine.txt").write_text("mine")
        dest.mkdir(parents=True)
        (dest / "theirs.txt").write_text("theirs")  # another process got there first
    assert names(dest) == ["theirs.txt"] and names(tmp_path) == ["deep"]
    (dest / "theirs.txt").unlink()                   # an empty folder may be filled
    with staged_folder(dest, replace=False) as stage:
        (stage / "mine.txt").write_text("mine")
    assert names(dest) == ["mine.txt"]


def test_leftovers_of_killed_processes_are_cleaned_and_a_set_aside_folder_restored(
        tmp_path: Path) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    pid = int(dead.stdout)                            # a process that has exited
    (tmp_path / f".out.partial-{pid}-abc").mkdir()
    (tmp_path / f".out.partial-{os.getpid()}-live").mkdir()   # this process: still staging
    (tmp_path / f".other.partial-{pid}-abc").mkdir()          # another destination's
    aside = tmp_path / f".out.old-{pid}-xyz"
    aside.mkdir()
    (aside / "summary.md").write_text("the previous report")
    clean_leftovers(tmp_path / "out")
    assert names(tmp_path) == [f".other.partial-{pid}-abc", f".out.partial-{os.getpid()}-live",
                               "out"]
    assert (tmp_path / "out" / "summary.md").read_text() == "the previous report"
