"""`run.mcap` read back with the `mcap` library: Foxglove schemas, every pose, the map, the
tasks' statuses and every event, as the run produced them."""

from __future__ import annotations

import json
import math
import warnings
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from bnmrta.io.mission_file import load_mission
from bnmrta.mission.result import MissionResult
from bnmrta.mission.simulate import run_mission
from bnmrta.report.files import write_report
from bnmrta.report.mcap import read_recording, write_mcap
from tests.conftest import MISSIONS


@pytest.fixture(scope="module")
def obstacle_run() -> MissionResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_mission(load_mission(MISSIONS / "ch9_unknown_obstacle.yaml"))


@pytest.fixture(scope="module")
def recording(obstacle_run: MissionResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    write_mcap(obstacle_run, path)
    return path


def decoded(path: Path, topics: list[str] | None = None) -> list[tuple[str, str, int, object]]:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(ch.topic, sc.name if sc else "", m.log_time, d)
                for sc, ch, m, d in reader.iter_decoded_messages(topics=topics)]


def test_channels_use_foxglove_schemas_and_json_schemas(recording: Path) -> None:
    with open(recording, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    by_topic = {ch.topic: (summary.schemas[ch.schema_id], ch.message_encoding)
                for ch in summary.channels.values()}
    expect = {"/tf": "foxglove.FrameTransform", "/robots": "foxglove.SceneUpdate",
              "/map": "foxglove.SceneUpdate", "/tasks": "foxglove.SceneUpdate",
              "/log": "foxglove.Log", "/robots/R1/pose": "foxglove.PoseInFrame",
              "/events": "bnmrta.Event", "/mrta/allocations": "bnmrta.Allocation"}
    for topic, name in expect.items():
        schema, encoding = by_topic[topic]
        assert schema.name == name
        if name.startswith("foxglove."):
            assert (schema.encoding, encoding) == ("protobuf", "protobuf")
        else:
            assert (schema.encoding, encoding) == ("jsonschema", "json")
            assert json.loads(schema.data)["title"] == name


def test_every_pose_sample_and_each_robots_last_pose(recording: Path,
                                                     obstacle_run: MissionResult) -> None:
    traj = obstacle_run.trajectory
    tf = decoded(recording, ["/tf"])
    assert len(tf) == len(traj)
    per_robot = Counter(rid for _, rid, _, _ in traj)
    for rid, n in per_robot.items():
        poses = decoded(recording, [f"/robots/{rid}/pose"])
        assert len(poses) == n
        last_t, _, x, y = [p for p in traj if p[1] == rid][-1]
        msg = poses[-1][3]
        assert (msg.pose.position.x, msg.pose.position.y) == (x, y)   # type: ignore[attr-defined]
        assert msg.frame_id == "map"                                  # type: ignore[attr-defined]
        assert poses[-1][2] == round(last_t * 1e9)
    last_tf = {d.child_frame_id: (d.translation.x, d.translation.y)    # type: ignore[attr-defined]
               for _, _, _, d in tf}
    assert last_tf == {rid: (x, y) for _, rid, x, y in traj}
    # the heading is the direction of travel: a unit quaternion about z
    q = tf[-1][3].rotation                                             # type: ignore[attr-defined]
    assert math.isclose(q.z ** 2 + q.w ** 2, 1.0) and q.x == q.y == 0.0


def test_map_has_every_obstacle_and_what_robots_sensed(recording: Path,
                                                       obstacle_run: MissionResult) -> None:
    m = obstacle_run.mission
    assert m.map is not None
    updates = decoded(recording, ["/map"])
    first = updates[0][3]
    ids = [e.id for e in first.entities]                               # type: ignore[attr-defined]
    assert ids[0] == "map/bounds"
    active = [b for b in m.map.obstacles if b.appears_at == 0.0]
    assert len(ids) == 1 + len(active)
    cube = first.entities[1].cubes[0]                                  # type: ignore[attr-defined]
    b = active[0]
    assert (cube.pose.position.x, cube.size.x) == ((b.min[0] + b.max[0]) / 2,
                                                   abs(b.max[0] - b.min[0]))
    sensed = [e for e in obstacle_run.events if e["kind"] == "obstacle_sensed"]
    later = [e.id for _, _, _, u in updates[1:] for e in u.entities]   # type: ignore[attr-defined]
    assert sensed and {f"obstacle/s{e['obstacle']}:{e['robot']}" for e in sensed} <= set(later)


def test_tasks_end_with_the_runs_statuses_and_events_are_all_there(
        recording: Path, obstacle_run: MissionResult) -> None:
    last: dict[str, str] = {}
    for _, _, _, u in decoded(recording, ["/tasks"]):
        for e in u.entities:                                           # type: ignore[attr-defined]
            last[e.id.removeprefix("task/")] = e.texts[0].text
    for tid in obstacle_run.completed:
        assert last[tid].startswith(f"{tid} completed")
    with open(recording, "rb") as f:
        raw = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/events"])]
    assert raw == json.loads(json.dumps(obstacle_run.events))
    logs = decoded(recording, ["/log"])
    assert len(logs) == len(obstacle_run.events)
    with open(recording, "rb") as f:
        allocs = [json.loads(m.data) for _, _, m in
                  make_reader(f).iter_messages(topics=["/mrta/allocations"])]
    assert allocs == [json.loads(json.dumps(p.to_json_dict())) for p in obstacle_run.processes]


def test_read_recording_gives_back_mission_events_poses(recording: Path,
                                                        obstacle_run: MissionResult) -> None:
    rec = read_recording(recording)
    assert rec.mission == obstacle_run.mission
    assert [(r, x, y) for _, r, x, y in rec.poses] == \
        [(r, x, y) for _, r, x, y in obstacle_run.trajectory]
    assert all(abs(a[0] - b[0]) <= 1e-9 for a, b in zip(rec.poses, obstacle_run.trajectory,
                                                         strict=True))
    assert rec.meta["verdict"] == obstacle_run.verdict
    assert float(rec.meta["end_time"]) == obstacle_run.end_time


def test_every_report_has_a_recording_and_a_replay(tmp_path: Path,
                                                   obstacle_run: MissionResult) -> None:
    files = write_report(obstacle_run, tmp_path)
    assert files["mcap"] == tmp_path / "run.mcap" and files["replay"] == tmp_path / "replay.gif"
    assert len(decoded(tmp_path / "run.mcap", ["/tf"])) == len(obstacle_run.trajectory)
    summary = (tmp_path / "summary.md").read_text()
    assert "![replay](replay.gif)" in summary and "run.mcap" in summary
    assert not list(tmp_path.glob(".*"))       # no temporary file left behind
