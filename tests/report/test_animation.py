"""`replay.gif`: the frames show the run as it went (the states come from the console's fold),
and the file is an animated GIF of them."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from bnmrta.io.mission_file import load_mission
from bnmrta.mission.result import MissionResult
from bnmrta.mission.simulate import run_mission
from bnmrta.report.animation import replay_frames, write_animation
from tests.conftest import MISSIONS


@pytest.fixture(scope="module")
def result() -> MissionResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_mission(load_mission(MISSIONS / "ch8_distributed.yaml"))


def test_frames_follow_the_run(result: MissionResult) -> None:
    frames = replay_frames(result, frames=12)
    assert [f.t for f in frames] == pytest.approx(
        [result.end_time * k / 11 for k in range(12)])
    start = {r.id: tuple(r.position) for r in result.mission.robots}
    assert {r["id"]: (r["x"], r["y"]) for r in frames[0].robots} == start
    last = {rid: (x, y) for _, rid, x, y in result.trajectory}
    assert {r["id"]: (r["x"], r["y"]) for r in frames[-1].robots} == last
    done = [sum(t["status"] == "completed" for t in f.tasks) for f in frames]
    assert done == sorted(done) and done[0] == 0 and done[-1] == len(result.completed)


def test_the_gif_has_every_frame_and_they_change(result: MissionResult, tmp_path: Path) -> None:
    path = write_animation(result, tmp_path / "replay.gif", frames=20, fps=10)
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == 20 and im.size == (448, 448)
        assert im.info["duration"] == 100 and im.info["loop"] == 0
        im.seek(0)
        first = np.asarray(im.convert("RGB"), dtype=int)
        im.seek(19)
        last = np.asarray(im.convert("RGB"), dtype=int)
    # robots moved and tasks changed colour: a visible share of the picture differs
    changed = (np.abs(first - last).sum(axis=2) > 30).mean()
    assert changed > 0.002
