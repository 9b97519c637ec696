"""`bnmrta.report.files`: every file of a report written atomically, the summary last."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import bnmrta.report.files as files
from bnmrta.mission.result import MissionResult
from bnmrta.mission.simulate import run_mission
from bnmrta.report.files import write_report
from tests.mission.conftest import MISSIONS, mission


@pytest.fixture(scope="module")
def result() -> MissionResult:
    return run_mission(mission("ch8_distributed"), seed=0)


def test_the_report_files_and_no_temporaries(tmp_path: Path, result: MissionResult) -> None:
    written = write_report(result, tmp_path / "rep")
    assert sorted(p.name for p in (tmp_path / "rep").iterdir()) == sorted(
        p.name for p in written.values())
    assert (tmp_path / "rep" / "paths.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "rep" / "timeline.csv").read_text().startswith("t,kind,robot,task,")


def test_the_summary_is_written_last(tmp_path: Path, result: MissionResult,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*args: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(files, "plot_gantt", broken)
    with pytest.raises(OSError):
        write_report(result, tmp_path / "rep")
    assert sorted(p.name for p in (tmp_path / "rep").iterdir()) == [
        "paths.png", "processes.json", "replay.gif", "run.mcap", "timeline.csv",
        "timeline.json"]


FULL_DISK = """
import resource, signal, sys, warnings
from pathlib import Path
warnings.simplefilter("ignore")
from bnmrta.io.mission_file import load_mission
from bnmrta.mission.simulate import run_mission
from bnmrta.report.files import write_report
result = run_mission(load_mission(sys.argv[1]), seed=1)
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # a write past the limit fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.RLIM_INFINITY))
write_report(result, Path(sys.argv[2]))
"""


def test_a_write_failing_midway_leaves_the_files_it_replaces(tmp_path: Path,
                                                              result: MissionResult) -> None:
    # a real short write: files may grow to 4 KiB only (as on a full disk); before, the report
    # was written in place and the failure left timeline.json cut off at 4 KiB
    rep = tmp_path / "rep"
    write_report(result, rep)
    before = {p.name: p.read_bytes() for p in rep.iterdir()}
    assert len(before["timeline.json"]) > 4096
    r = subprocess.run([sys.executable, "-c", FULL_DISK, str(MISSIONS / "ch8_distributed.yaml"),
                        str(rep)], capture_output=True, text=True, check=False)
    assert r.returncode == 1 and "File too large" in r.stderr
    assert {p.name: p.read_bytes() for p in rep.iterdir()} == before
