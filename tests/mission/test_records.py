"""`bnmrta.mission.records`: a run's attempts as training records, one run per report folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from bnmrta.errors import InputError
from bnmrta.learning.store import read_records
from bnmrta.mission.records import records_source, store_records
from bnmrta.mission.simulate import run_mission
from tests.mission.conftest import mission


def test_a_report_folder_holds_one_run_of_records(tmp_path: Path) -> None:
    result = run_mission(mission("ch8_distributed"), seed=0)
    assert store_records(result, tmp_path) == 8
    assert len(read_records(tmp_path / "records.sqlite")) == 8
    # a second run into the same folder would mix two runs: refused, nothing appended
    with pytest.raises(InputError) as e:
        store_records(result, tmp_path)
    assert str(e.value) == (f"{tmp_path / 'records.sqlite'}: already holds a run's records (one "
                            "run per report folder)")
    assert len(read_records(tmp_path / "records.sqlite")) == 8
    assert len(read_records(tmp_path / "kb" / "R3.sqlite")) == 2


def test_records_source(tmp_path: Path) -> None:
    (tmp_path / "rep").mkdir()
    with pytest.raises(InputError, match="not a report folder"):
        records_source(tmp_path / "rep")
    (tmp_path / "rep" / "records.sqlite").touch()
    assert records_source(tmp_path / "rep") == tmp_path / "rep" / "records.sqlite"
    assert records_source(tmp_path / "r.csv") == tmp_path / "r.csv"
