"""`run_mission`'s knowledge-base folder: new or empty, never another run's emptied."""

from __future__ import annotations

from pathlib import Path

import pytest

from bnmrta.errors import InputError
from bnmrta.mission.simulate import run_mission
from tests.mission.conftest import mission


def test_a_kb_folder_holding_knowledge_bases_is_refused_not_emptied(tmp_path: Path) -> None:
    kb = tmp_path / "kb"
    result = run_mission(mission("ch8_distributed"), seed=0, kb_dir=kb)
    assert result.success and result.kb_dir == kb
    before = {p.name: p.read_bytes() for p in kb.iterdir()}
    assert "R3.sqlite" in before
    with pytest.raises(InputError) as e:
        run_mission(mission("ch8_distributed"), seed=1, kb_dir=kb)
    assert str(e.value) == (f"{kb}: kb_dir: is not empty: a run writes its knowledge bases "
                            "into a new or empty folder")
    assert {p.name: p.read_bytes() for p in kb.iterdir()} == before
