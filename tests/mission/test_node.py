"""Assembling a robot's node (`bnmrta.mission.node`): a fresh knowledge base is seeded, one of
this mission is rejoined, and a restarted robot gives back the task it was executing instead of
resuming it (its team may have given the task to another robot while it was down). A backup
agent taking over inside a running process resumes instead: `tests/mission/test_robustness.py`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from bnmrta.agents.settings import Settings
from bnmrta.errors import InputError
from bnmrta.io.tables_file import mission_tables
from bnmrta.mission.node import assemble_robot, open_kb
from bnmrta.runtime.sim import SimRuntime
from bnmrta.world.sim import World

from .conftest import mission


def _start_robot(kb_path: Path, robot_id: str, *,
                 fresh: bool) -> tuple[list[tuple[str, dict[str, Any]]], Any, float]:
    """Robot `robot_id` of the Chapter 8 centralized mission alone on a simulated network,
    started and run for two mission seconds; its events, its KB and how far it moved (m)."""
    m = mission("ch8_centralized")
    rt = SimRuntime(m.network, seed=0)
    world = World(m, rt, 0)
    events: list[tuple[str, dict[str, Any]]] = []
    robot = assemble_robot(m, robot_id, rt, world.hardware(robot_id),
                           lambda kind, data: events.append((kind, data)), kb_path=kb_path,
                           settings=Settings.from_mission(m, mission_tables(m)), fresh=fresh)
    start = world.pose_now(robot_id)
    robot.node.start()
    rt.run(until=2.0)
    end = world.pose_now(robot_id)
    return events, robot.kb, ((end[0] - start[0]) ** 2 + (end[1] - start[1]) ** 2) ** 0.5


def test_a_kb_of_another_mission_is_refused(tmp_path: Path) -> None:
    kb, rejoined = open_kb(mission("ch8_distributed"), "R1", tmp_path / "R1.sqlite", fresh=True)
    kb.close()
    assert not rejoined
    with pytest.raises(InputError, match="knowledge base of mission"):
        open_kb(mission("ch8_centralized"), "R1", tmp_path / "R1.sqlite", fresh=False)


def test_a_restarted_robot_gives_its_task_back_instead_of_resuming_it(tmp_path: Path) -> None:
    path = tmp_path / "R3.sqlite"
    kb, rejoined = open_kb(mission("ch8_centralized"), "R3", path, fresh=True)
    assert not rejoined
    # what the KB held when the process was killed -9 in the middle of T1
    kb.set_meta("executing", "T1")
    kb.set_meta("attempt", {"started": 3.0, "evidence": {}})
    kb.update_robot("R3", task="T1", set_task=True)
    kb.close()

    events, kb, moved = _start_robot(path, "R3", fresh=False)
    kinds = [(k, d.get("task"), d.get("reason")) for k, d in events]
    assert ("task_abandoned", "T1", "restarted") in kinds
    assert not any(k == "task_started" for k, _, _ in kinds), kinds
    assert moved == 0.0                 # it did not drive on towards T1
    assert kb.get_meta("executing") is None and kb.get_meta("restarted") is None
    assert kb.robot_record("R3").task is None
    assert kb.attempts() == []          # its computer died, not the attempt

