"""`bnmrta.report.folder`: what a report destination may be, and a report moved into place only
when its summary is written."""

from __future__ import annotations

from pathlib import Path

import pytest

from bnmrta.errors import InputError
from bnmrta.report.folder import IncompleteReport, check_report_destination, staged_report


def names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize("entry", ["summary.md", "records.sqlite", "timeline.json", "live.json",
                                   "kb"])
def test_a_folder_holding_any_part_of_a_report_needs_overwrite(tmp_path: Path,
                                                               entry: str) -> None:
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / entry).mkdir() if entry == "kb" else (rep / entry).write_text("x")
    with pytest.raises(InputError, match="already holds a run's report; give --overwrite"):
        check_report_destination(rep, "--report", overwrite=False)
    check_report_destination(rep, "--report", overwrite=True)


def test_new_and_empty_folders_are_fine_anything_else_never(tmp_path: Path) -> None:
    check_report_destination(tmp_path / "new" / "rep", "--report", overwrite=False)
    (tmp_path / "empty").mkdir()
    check_report_destination(tmp_path / "empty", "--report", overwrite=False)
    (tmp_path / "home").mkdir()
    (tmp_path / "home" / "thesis.tex").write_text("mine")
    for overwrite in (False, True):
        with pytest.raises(InputError) as e:
            check_report_destination(tmp_path / "home", "--report", overwrite=overwrite)
        assert str(e.value) == (f"{tmp_path / 'home'}: --report: is not empty and holds no "
                                "report; give a new or empty folder")
    assert names(tmp_path) == ["empty", "home"]


def test_a_report_without_its_summary_is_not_moved_into_place(tmp_path: Path) -> None:
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "summary.md").write_text("the earlier run")
    with pytest.raises(IncompleteReport), \
            staged_report(rep, "--report", overwrite=True) as stage:
        (stage / "timeline.json").write_text("[]")  # the world died before the summary
    assert names(tmp_path) == ["rep"] and names(rep) == ["summary.md"]
    with staged_report(rep, "--report", overwrite=True) as stage:
        (stage / "timeline.json").write_text("[]")
        (stage / "summary.md").write_text("the new run")
    assert names(rep) == ["summary.md", "timeline.json"]
    assert (rep / "summary.md").read_text() == "the new run"


def test_another_run_filling_the_folder_meanwhile_is_one_line(tmp_path: Path) -> None:
    rep = tmp_path / "rep"
    with pytest.raises(InputError) as e, \
            staged_report(rep, "--report", overwrite=False) as stage:
        (stage / "summary.md").write_text("mine")
        rep.mkdir()
        (rep / "summary.md").write_text("theirs")
    assert str(e.value) == (f"{rep}: --report: another run wrote a report there meanwhile; "
                            "this run's report was not kept")
    assert (rep / "summary.md").read_text() == "theirs" and names(tmp_path) == ["rep"]
