"""`bnmrta.io.files` writing: one file atomically, several all or nothing."""

from __future__ import annotations

from pathlib import Path

import pytest

from bnmrta.io.files import write_atomic, write_together


def test_several_files_all_or_nothing(tmp_path: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "blocked" / "b.png"
    a.write_text("earlier")
    (tmp_path / "blocked").write_text("a file where a folder should be")
    with pytest.raises(OSError):
        write_together({a: "new", b: b"png"})
    assert a.read_text() == "earlier"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.yaml", "blocked"]  # no temp files
    b = tmp_path / "ok" / "b.png"
    write_together({a: "new", b: b"png"})
    assert a.read_text() == "new" and b.read_bytes() == b"png"


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    p = tmp_path / "t.yaml"
    p.write_text("old")
    with pytest.raises(TypeError):
        write_atomic(p, 42)  # type: ignore[arg-type]
    assert p.read_text() == "old" and [x.name for x in tmp_path.iterdir()] == ["t.yaml"]
