"""`run.mcap`: a run as a recording in the robotics ecosystem's format (MCAP, Foxglove schemas).

Written from a `MissionResult` with the `mcap` library and Foxglove's published protobuf
schemas (`foxglove-schemas-protobuf`), so it opens in Foxglove and in the MCAP tools. Log time
is mission time (nanoseconds from mission time 0). Topics:

- `/tf` (`foxglove.FrameTransform`): every true pose sample, frame `map` to frame `<robot>`
  (heading: the direction of travel);
- `/robots/<id>/pose` (`foxglove.PoseInFrame`): the same samples, one topic per robot;
- `/robots` (`foxglove.SceneUpdate`): one entity per robot in its own frame (a cylinder and
  its name), so it moves with `/tf`;
- `/map` (`foxglove.SceneUpdate`): the bounds, the obstacles as cubes (grey known, red unknown
  to the robots), obstacles as they appear, what robots sensed (orange);
- `/tasks` (`foxglove.SceneUpdate`): each task's point coloured by its status, at every change;
- `/log` (`foxglove.Log`): one line per event;
- `/events` (JSON, schema `bnmrta.Event`): every event of the timeline as it is;
- `/mrta/allocations` (JSON, schema `bnmrta.Allocation`): each MRTA process (offered tasks,
  bidders, rate table, allocation).

The mission itself is attached (`mission.json`) and the run's verdict is metadata (`bnmrta`),
so `read_recording` gives back what a replay needs: the mission, the events and the poses.

>>> import tempfile, pathlib
>>> from bnmrta.io.mission_file import load_mission
>>> from bnmrta.mission.simulate import run_mission
>>> result = run_mission(load_mission("missions/ch8_distributed.yaml"))
>>> path = pathlib.Path(tempfile.mkdtemp()) / "run.mcap"
>>> write_mcap(result, path)
>>> rec = read_recording(path)
>>> t, robot, x, y = rec.poses[-1]
>>> rec.mission.name, len(rec.poses) == len(result.trajectory)
('ch8-distributed', True)
>>> (robot, x, y) == result.trajectory[-1][1:]
True
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.message import Message as ProtoMessage
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set

from bnmrta.core.domain import Mission
from bnmrta.io.files import write_atomic
from bnmrta.serve.view import MissionView

if TYPE_CHECKING:
    from bnmrta.mission.result import MissionResult

MAP_FRAME = "map"
#: a robot's drawn size (inches): the thesis's Linkbots are about this wide
ROBOT_RADIUS = 1.5
TASK_COLORS = {"pending": (0.6, 0.6, 0.6), "released": (0.12, 0.47, 0.71),
               "allocated": (0.58, 0.4, 0.74), "in progress": (1.0, 0.5, 0.05),
               "completed": (0.17, 0.63, 0.17), "cancelled": (0.1, 0.1, 0.1)}
ROBOT_COLORS = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
                (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5),
                (0.74, 0.74, 0.13), (0.09, 0.75, 0.81)]
_WARN = frozenset({"robot_failure", "node_crashed", "task_failed", "blocked", "refused",
                   "skill_malfunction", "obstacle_appeared", "takeover"})

JSON_SCHEMA = "https://json-schema.org/draft/2020-12/schema"
EVENT_SCHEMA = {"$schema": JSON_SCHEMA, "title": "bnmrta.Event",
                "description": "One event of a bnmrta mission's timeline (agents and world).",
                "type": "object", "required": ["kind", "t"],
                "properties": {"kind": {"type": "string"}, "t": {"type": "number"},
                               "robot": {"type": ["string", "null"]},
                               "task": {"type": ["string", "null"]}},
                "additionalProperties": True}
ALLOCATION_SCHEMA = {"$schema": JSON_SCHEMA, "title": "bnmrta.Allocation",
                     "description": "One MRTA process: offered tasks, bidders, rates "
                                    "(robots x tasks), the allocation.",
                     "type": "object",
                     "required": ["process", "t", "tasks", "robots", "rates", "assignments"],
                     "properties": {
                         "process": {"type": "string"}, "t": {"type": "number"},
                         "auctioneer": {"type": "string"},
                         "reasons": {"type": "array", "items": {"type": "string"}},
                         "tasks": {"type": "array", "items": {"type": "string"}},
                         "robots": {"type": "array", "items": {"type": "string"}},
                         "rates": {"type": "array",
                                   "items": {"type": "array", "items": {"type": "number"}}},
                         "assignments": {"type": "object", "additionalProperties": {
                             "type": "array", "items": {"type": "string"}}}},
                     "additionalProperties": True}


# ---------------------------------------------------------------------------- writing
def _ns(t: float) -> int:
    return max(0, round(t * 1e9))


def _stamp(t: float) -> Timestamp:
    ns = _ns(t)
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _yaw(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _color(rgb: tuple[float, float, float], a: float = 1.0) -> Color:
    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)


def _cube(box: list[list[float]], rgb: tuple[float, float, float], a: float,
          height: float) -> CubePrimitive:
    (x0, y0), (x1, y1) = box
    return CubePrimitive(
        pose=Pose(position=Vector3(x=(x0 + x1) / 2, y=(y0 + y1) / 2, z=height / 2),
                  orientation=_yaw(0.0)),
        size=Vector3(x=abs(x1 - x0), y=abs(y1 - y0), z=height), color=_color(rgb, a))


def _text(x: float, y: float, z: float, text: str) -> TextPrimitive:
    return TextPrimitive(pose=Pose(position=Vector3(x=x, y=y, z=z), orientation=_yaw(0.0)),
                         billboard=True, font_size=14.0, scale_invariant=True,
                         color=_color((0.1, 0.1, 0.1)), text=text)


class _Recording:
    """Messages collected per topic, written in log-time order."""

    def __init__(self) -> None:
        self.items: list[tuple[int, int, str, bytes, str]] = []
        self._n = 0

    def proto(self, topic: str, t: float, msg: ProtoMessage) -> None:
        self._n += 1
        self.items.append((_ns(t), self._n, topic, msg.SerializeToString(),
                           type(msg).DESCRIPTOR.full_name))

    def json(self, topic: str, t: float, doc: dict[str, Any], schema: str) -> None:
        self._n += 1
        data = json.dumps(doc, separators=(",", ":"), default=str).encode()
        self.items.append((_ns(t), self._n, topic, data, schema))

    def write(self, out: Any, mission: Mission, meta: dict[str, str]) -> None:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start(profile="", library="bnmrta")
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        json_schemas = {"bnmrta.Event": EVENT_SCHEMA, "bnmrta.Allocation": ALLOCATION_SCHEMA}
        protos = {m.DESCRIPTOR.full_name: m for m in
                  (FrameTransform, PoseInFrame, SceneUpdate, Log)}
        for _, _, topic, _, schema in self.items:
            if schema not in schemas:
                if schema in json_schemas:
                    schemas[schema] = w.register_schema(
                        schema, "jsonschema", json.dumps(json_schemas[schema]).encode())
                else:
                    schemas[schema] = w.register_schema(
                        schema, "protobuf",
                        build_file_descriptor_set(protos[schema]).SerializeToString())
            if topic not in channels:
                channels[topic] = w.register_channel(
                    topic, "json" if schema in json_schemas else "protobuf", schemas[schema])
        seq: dict[str, int] = {}
        for ns, _, topic, data, _ in sorted(self.items):
            seq[topic] = seq.get(topic, 0) + 1
            w.add_message(channels[topic], log_time=ns, data=data, publish_time=ns,
                          sequence=seq[topic])
        w.add_attachment(0, 0, "mission.json", "application/json",
                         json.dumps(mission.model_dump(mode="json")).encode())
        w.add_metadata("bnmrta", meta)
        w.finish()  # type: ignore[no-untyped-call]  # mcap's signature lacks "-> None"


def write_mcap(result: MissionResult, path: Path) -> None:
    """Write `run.mcap` for `result` (atomically: a reader never sees half a file)."""
    rec = _Recording()
    m = result.mission
    _robots(rec, m)
    _poses(rec, result.trajectory)
    _map_and_tasks(rec, m, result.events)
    for e in result.events:
        t = float(e.get("t", 0.0))
        rec.json("/events", t, e, "bnmrta.Event")
        rec.proto("/log", t, Log(
            timestamp=_stamp(t), level=Log.WARNING if e["kind"] in _WARN else Log.INFO,
            message=_log_line(e), name=str(e.get("robot") or "world")))
    for p in result.processes:
        rec.json("/mrta/allocations", p.t, p.to_json_dict(), "bnmrta.Allocation")
    meta = {"mission": m.name, "seed": str(result.seed), "success": str(result.success).lower(),
            "verdict": result.verdict, "end_time": repr(result.end_time),
            "time": "mission seconds from 0"}
    buf = io.BytesIO()
    rec.write(buf, m, meta)
    write_atomic(path, buf.getvalue())


def _robots(rec: _Recording, m: Mission) -> None:
    entities = []
    for i, r in enumerate(m.robots):
        rgb = ROBOT_COLORS[i % len(ROBOT_COLORS)]
        entities.append(SceneEntity(
            timestamp=_stamp(0.0), frame_id=r.id, id=f"robot/{r.id}", frame_locked=True,
            cylinders=[CylinderPrimitive(
                pose=Pose(position=Vector3(x=0.0, y=0.0, z=0.5), orientation=_yaw(0.0)),
                size=Vector3(x=2 * ROBOT_RADIUS, y=2 * ROBOT_RADIUS, z=1.0),
                bottom_scale=1.0, top_scale=1.0, color=_color(rgb))],
            texts=[_text(0.0, 0.0, 2.5, r.id)]))
    rec.proto("/robots", 0.0, SceneUpdate(entities=entities))


def _poses(rec: _Recording, trajectory: list[tuple[float, str, float, float]]) -> None:
    last: dict[str, tuple[float, float, float]] = {}
    for t, rid, x, y in trajectory:
        px, py, yaw = last.get(rid, (x, y, 0.0))
        if math.hypot(x - px, y - py) > 1e-9:
            yaw = math.atan2(y - py, x - px)
        last[rid] = (x, y, yaw)
        q = _yaw(yaw)
        rec.proto("/tf", t, FrameTransform(
            timestamp=_stamp(t), parent_frame_id=MAP_FRAME, child_frame_id=rid,
            translation=Vector3(x=x, y=y, z=0.0), rotation=q))
        rec.proto(f"/robots/{rid}/pose", t, PoseInFrame(
            timestamp=_stamp(t), frame_id=MAP_FRAME,
            pose=Pose(position=Vector3(x=x, y=y, z=0.0), orientation=q)))


def _map_and_tasks(rec: _Recording, m: Mission, events: list[dict[str, Any]]) -> None:
    """The map and the tasks at the start, then every change, as `MissionView` folds them."""
    view = MissionView(m)
    (x0, y0), (x1, y1) = view.snapshot()["mission"]["bounds"]
    floor = SceneEntity(timestamp=_stamp(0.0), frame_id=MAP_FRAME, id="map/bounds",
                        cubes=[_cube([[x0, y0], [x1, y1]], (0.95, 0.95, 0.93), 1.0, 0.02)])
    rec.proto("/map", 0.0, SceneUpdate(entities=[floor, *(
        _obstacle(o, 0.0) for o in view.obstacles.values() if o.active)]))
    rec.proto("/tasks", 0.0, SceneUpdate(entities=[_task(t.as_json(), 0.0)
                                                   for t in view.tasks.values()]))
    status = {tid: t.status for tid, t in view.tasks.items()}
    for e in events:
        t = float(e.get("t", 0.0))
        before = view.rev
        view.apply(e)
        changed_obstacles = [o for o in view.obstacles.values() if o.rev > before and o.active]
        if changed_obstacles:
            rec.proto("/map", t, SceneUpdate(entities=[_obstacle(o, t)
                                                       for o in changed_obstacles]))
        changed = [x for tid, x in view.tasks.items() if status.get(tid) != x.status]
        if changed:
            for x in changed:
                status[x.id] = x.status
            rec.proto("/tasks", t, SceneUpdate(entities=[_task(x.as_json(), t)
                                                         for x in changed]))


def _obstacle(o: Any, t: float) -> SceneEntity:
    rgb, a = ((1.0, 0.55, 0.0), 0.7) if o.source == "sensed" else \
        ((0.45, 0.45, 0.45), 0.9) if o.known else ((0.84, 0.15, 0.16), 0.35)
    return SceneEntity(timestamp=_stamp(t), frame_id=MAP_FRAME, id=f"obstacle/{o.id}",
                       cubes=[_cube(o.box, rgb, a, 3.0 if o.source != "sensed" else 3.2)],
                       metadata=[])


def _task(t: dict[str, Any], at: float) -> SceneEntity:
    x, y = t["target"]
    rgb = TASK_COLORS.get(t["status"], (0.6, 0.6, 0.6))
    holders = f" {'+'.join(t['holders'])}" if t["holders"] else ""
    return SceneEntity(
        timestamp=_stamp(at), frame_id=MAP_FRAME, id=f"task/{t['id']}",
        spheres=[SpherePrimitive(pose=Pose(position=Vector3(x=x, y=y, z=0.5),
                                           orientation=_yaw(0.0)),
                                 size=Vector3(x=1.5, y=1.5, z=1.5), color=_color(rgb))],
        texts=[_text(x, y, 2.0, f"{t['id']} {t['status']}{holders}")])


def _log_line(e: dict[str, Any]) -> str:
    """One event as a line of text."""
    kind = e["kind"]
    if kind == "allocation":
        given = ", ".join(f"{t} {'+'.join(rs)}" for t, rs in dict(e["assignments"]).items())
        return f"MRTA process {e.get('process')}: {given or 'nothing allocated'}"
    rest = {k: v for k, v in e.items()
            if k not in ("kind", "t", "robot", "agent", "rates", "spec", "boxes")}
    return f"{kind} " + " ".join(f"{k}={v}" for k, v in rest.items())


# ---------------------------------------------------------------------------- reading
@dataclass(frozen=True)
class Recording:
    """What `run.mcap` gives back: the mission, every event, every pose sample (time order)."""

    mission: Mission
    events: list[dict[str, Any]]
    poses: list[tuple[float, str, float, float]]
    meta: dict[str, str]


def read_recording(path: Path) -> Recording:
    """The mission, events and poses of a `run.mcap` (ValueError when it is not one of ours)."""
    try:
        return _read(path)
    except McapError as e:
        raise ValueError(f"{path}: {e}") from None


def _read(path: Path) -> Recording:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        mission_doc: dict[str, Any] | None = None
        for att in reader.iter_attachments():
            if att.name == "mission.json":
                mission_doc = json.loads(att.data)
        meta: dict[str, str] = {}
        for md in reader.iter_metadata():
            if md.name == "bnmrta":
                meta = dict(md.metadata)
        if mission_doc is None:
            raise ValueError(f"{path}: no mission.json attachment (not a bnmrta recording)")
        events: list[dict[str, Any]] = []
        poses: list[tuple[float, str, float, float]] = []
        for _, _, message in reader.iter_messages(topics=["/events"]):
            events.append(json.loads(message.data))
        for _, _, _, decoded in reader.iter_decoded_messages(topics=["/tf"]):
            poses.append((_seconds(decoded.timestamp), str(decoded.child_frame_id),
                          float(decoded.translation.x), float(decoded.translation.y)))
    return Recording(Mission.model_validate(mission_doc), events, poses, meta)


def _seconds(ts: Any) -> float:
    return (int(ts.seconds) * 1_000_000_000 + int(ts.nanos)) / 1e9


def iter_topics(path: Path) -> Iterator[tuple[str, str, int]]:
    """(topic, schema name, message count) of every channel of an MCAP file."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        return
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        yield ch.topic, schema.name if schema else "", counts.get(cid, 0)
