"""Helpers for the mission tests: the shipped missions; the live fixtures of the runtime tests."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from bnmrta.core.domain import Mission
from bnmrta.io.mission_file import load_mission
from tests.runtime.conftest import spawn, team_key  # noqa: F401 (fixtures)

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def mission(name: str) -> Mission:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_mission(MISSIONS / f"{name}.yaml")


@pytest.fixture(autouse=True)
def _quiet_tables() -> object:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        yield
