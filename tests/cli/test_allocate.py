"""`allocate_command`: thesis CSVs against the shipped Chapter 8 mission, JSON and text."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
from rich.console import Console

from bnmrta.cli.allocate import allocate_command
from bnmrta.errors import InputError
from tests.allocation.conftest import THESIS_RATES

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "ch8_distributed.yaml"


def _run(*args: object) -> str:
    buf = io.StringIO()
    console = Console(file=buf, width=120, highlight=False, color_system=None)
    assert allocate_command(*args, console=console) == 0  # type: ignore[arg-type]
    return buf.getvalue()


def test_json_with_printed_rates() -> None:
    out = _run(MISSION, THESIS_RATES / "table_8_13.csv", "exact", True)
    doc = json.loads(out)
    assert doc["assignments"] == {"T5": ["R1", "R2"], "T6": ["R3"]}
    assert doc["unassigned_robots"] == ["R4", "R5", "R6"]
    assert doc["unallocated_tasks"] == []
    assert doc["optimal"] is True
    assert doc["solver"] == "exact"
    assert doc["objective"] == pytest.approx(1.350962)
    assert set(doc) >= {"assignments", "unassigned_robots", "unallocated_tasks", "objective",
                        "optimal", "solver", "seconds"}


def test_text_output_is_laid_out_like_the_thesis() -> None:
    out = _run(MISSION, THESIS_RATES / "table_8_12.csv", "greedy", False)
    assert "Task 4" in out and "Robot 6" in out
    assert "0.662591*" in out  # Robot 4 on Task 4 is chosen
    assert "Task 4: Robot 4 and Robot 5" in out
    assert "not proven optimal" in out


def test_unknown_solver_and_bad_files_are_input_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="unknown solver 'simplex'"):
        allocate_command(MISSION, None, "simplex", False)
    with pytest.raises(InputError, match=r"missing\.csv: no such file"):
        allocate_command(MISSION, tmp_path / "missing.csv", "exact", False)
    bad = tmp_path / "bad.csv"
    bad.write_text("robot,T1\nR1,1.5\n")
    with pytest.raises(InputError, match=r"robot R1 for task T1 is 1\.5"):
        allocate_command(MISSION, bad, "exact", False)
    stranger = tmp_path / "stranger.csv"
    stranger.write_text("robot,T9\nR1,0.5\n")
    with pytest.raises(InputError, match="task 'T9' is not in the mission"):
        allocate_command(MISSION, stranger, "exact", False)


def test_cbba_on_an_mr_table_is_an_input_error() -> None:
    with pytest.raises(InputError, match="CBBA handles SR tasks only"):
        allocate_command(MISSION, THESIS_RATES / "table_8_13.csv", "cbba", True)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_rates_from_the_task_networks() -> None:
    # Without --rates: the mission's own networks for the tasks released at the start.
    doc = json.loads(_run(MISSION, None, "exact", True))
    assert doc["assignments"] == {"T1": ["R3"], "T3": ["R6"]}


def test_a_non_utf8_or_foreign_digit_rate_file_is_one_line(tmp_path: Path) -> None:
    import subprocess
    import sys

    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"robot,T1,T3\nR1,0.5,0.4\nR2,0.\xb5,0.1\n")
    r = subprocess.run([sys.executable, "-m", "bnmrta.cli", "allocate", str(MISSION), "--rates",
                        str(bad)], capture_output=True, text=True, check=False, timeout=120)
    assert r.returncode == 2
    assert r.stderr.splitlines()[-1] == (f"error: {bad}: line 3: not UTF-8 text (byte 0xb5 at "
                                         "offset 28)")
    assert "Traceback" not in r.stderr and r.stdout == ""
    digits = tmp_path / "digits.csv"
    digits.write_text("robot,T1,T3\nR1,0.5,0.4\nR2,0.١,0.1\n", encoding="utf-8")
    with pytest.raises(InputError) as e:
        allocate_command(MISSION, digits, "exact", False)
    assert str(e.value) == (f"{digits}: rate table line 3: robot R2, task T1: '0.١' is not a "
                            "number (ASCII digits)")


def _unstaffable_mission(tmp_path: Path) -> Path:
    p = tmp_path / "m.yaml"
    p.write_text(
        "cpts: expert\nrobots:\n"
        "  - {id: R1, skills: [driving, camera], battery: 3.3, position: [0, 0]}\n"
        "  - {id: R2, skills: [driving, camera], battery: 3.3, position: [2, 0]}\n"
        "tasks:\n"
        "  - {id: T1, robots: 3, skills: [driving, camera], target: [5, 5]}\n"
        "  - {id: T2, skills: [driving, camera], target: [1, 1]}\n")
    return p


def test_an_unstaffable_task_is_never_called_allocated(tmp_path: Path) -> None:
    p = _unstaffable_mission(tmp_path)
    with pytest.warns(UserWarning, match="T1 needs 3 robots; the mission has 2 robots working"):
        out = _run(p, None, "exact", False)
    assert "every task allocated" not in out
    assert "Task 1: unallocated (cannot be staffed: needs 3 robots, 2 above the threshold)" in out
    assert "optimal: every staffable task allocated (1 cannot be staffed)" in out
    with pytest.warns(UserWarning):
        doc = json.loads(_run(p, None, "exact", True))
    assert doc["unallocated_tasks"] == ["T1"] and doc["assignments"] == {"T2": ["R1"]}
    assert doc["status"].startswith("optimal: every staffable task allocated (1 cannot")
