"""A report folder as a destination: one run per folder, written whole or not at all.

A run builds its whole report, knowledge bases included, in a staging folder beside the
destination (`bnmrta.io.outputs.staged_folder`) and moves it into place only once it is
complete, its `summary.md` written last. So a run that fails, is interrupted or is killed
leaves the previous report exactly as it was, and a completed one leaves exactly one run.

What a destination may be: a new or empty folder; a folder holding a report only with
`--overwrite` (the whole folder is then replaced, once the new report is complete); never a
file, a folder holding anything else, or a place that cannot be written (`InputError` naming
the option and the path, before the run starts).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from bnmrta.errors import InputError
from bnmrta.io.outputs import DestinationTaken, check_output_folder, staged_folder

#: Written last: a folder without it holds no complete report.
SUMMARY = "summary.md"
#: What makes a folder a report (a current one, or a partial one left by an older bnmrta).
REPORT_ENTRIES = frozenset({SUMMARY, "records.sqlite", "timeline.json", "live.json", "kb"})


class IncompleteReport(Exception):
    """The staged report has no summary (a live world died before writing it): nothing was
    moved into place."""


def holds_report(folder: Path) -> bool:
    """Whether the folder holds a report (any of `REPORT_ENTRIES`)."""
    return any((folder / name).exists() for name in REPORT_ENTRIES)


def check_report_destination(path: str | Path, option: str, *, overwrite: bool) -> None:
    """Refuse a report destination the run could not (or must not) write, before it starts.

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = (Path(d) / "summary.md").write_text("# an earlier run")
    ...     check_report_destination(d, "--report", overwrite=True)   # replaced when complete
    ...     try:
    ...         check_report_destination(d, "--report", overwrite=False)
    ...     except InputError as e:
    ...         print(e.message)
    already holds a run's report; give --overwrite to replace it, or another folder
    """
    p = Path(path)
    check_output_folder(p, option)
    if not p.is_dir() or not any(p.iterdir()):
        return
    if not holds_report(p):
        raise InputError(str(p), option, "is not empty and holds no report; give a new or "
                                         "empty folder")
    if not overwrite:
        raise InputError(str(p), option, "already holds a run's report; give --overwrite to "
                                         "replace it, or another folder")


@contextmanager
def staged_report(dest: str | Path, option: str, *, overwrite: bool) -> Iterator[Path]:
    """Check `dest`, yield the staging folder to write the whole report into, and move it into
    place when the body returns with the summary written; `IncompleteReport` otherwise.

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     with staged_report(Path(d) / "rep", "--report", overwrite=False) as stage:
    ...         _ = (stage / "summary.md").write_text("# run")
    ...     print([p.name for p in Path(d).iterdir()],
    ...           [p.name for p in (Path(d) / "rep").iterdir()])
    ['rep'] ['summary.md']
    """
    check_report_destination(dest, option, overwrite=overwrite)
    try:
        with staged_folder(dest, replace=overwrite) as stage:
            yield stage
            if not (stage / SUMMARY).is_file():
                raise IncompleteReport(f"{dest}: no report was written; the folder is left as "
                                       "it was")
    except DestinationTaken:
        raise InputError(str(dest), option, "another run wrote a report there meanwhile; "
                                            "this run's report was not kept") from None
