"""`bnmrta network`: export and draw one task's network from a mission file."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from bnmrta.cli.network import network_command
from bnmrta.errors import InputError
from tests.conftest import MISSIONS
from tests.io.test_export import _agrum_posterior, _ch8_network


def test_network_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = MISSIONS / "ch8_centralized.yaml"
    out = tmp_path / "t1.bifxml"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert network_command(mission, "T1", "R1", "xmlbif", out, "expert") == 0
        assert "success rate 0.268738" in capsys.readouterr().out
        net = _ch8_network()
        assert _agrum_posterior(out, net) == pytest.approx(0.26873811461, abs=1e-12)
        assert network_command(mission, "T3", "R4", "png", tmp_path / "d.png", None) == 0
        for args, field in ((("T9", "R1", "bif"), "task"), (("T1", "R9", "bif"), "robot"),
                            (("T1", "R1", "dot"), "format"), (("T1", "R1", "bif"), "cpts")):
            with pytest.raises(InputError) as e:
                network_command(mission, *args, tmp_path / "x", None)
            assert e.value.field == field and e.value.source == str(mission)
            assert "\n" not in str(e.value)
    assert not (tmp_path / "x").exists()
