"""Mission families: generators of random missions of a kind, for campaigns and `bnmrta generate`.

A family is a function of a seed and a few parameters (team size, task mix, fault rates, map
size) that returns a `Mission`; the same seed and parameters give the same mission on every
machine (one `numpy.random.Generator` seeded with the family's name, the seed and nothing else).
Two families ship:

* `search_rescue`, after the thesis's Chapter 9: camera robots search sites of a wreck (a
  detection task each, high priority); where a target is found an arm robot carries it to a
  safe point (a delivery task released by `found:`), and at the end every camera robot gathers
  at a meeting point (`all:camera`). The search area is strewn with obstacles of Chapter 9's
  two sizes; some are not on the map.
* `warehouse`, pick and carry: shelves in rows are the obstacles, orders (a pick at a shelf
  face carried to a packing station) arrive over time, and camera robots make inventory scans,
  some in pairs. (No order needs two robots: the agents do not yet carry one target
  together, each member would try to pick it up.)

Generated missions use the uncertain world (`world: {model: uncertain}`, docs/world.md): hidden
skill conditions (Bad with probability `p_bad`), per-use failures, stalls, brown-outs, and
random faults at the family's rates (per robot per minute for failures and degradations, per
minute for new obstacles), which the world draws from its own seeded streams, so every policy
run on a mission meets the same world.

>>> m = generate("search_rescue", 7)
>>> len(m.robots), len(m.tasks), m.tasks[1].release
(6, 7, ('found:detect1',))
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from bnmrta.core.domain import Box, Mission, Point
from bnmrta.errors import InputError
from bnmrta.world.grid import PlanningError, mission_grid
from bnmrta.world.travel import corners, travel_seconds

Rng = np.random.Generator


@dataclass(frozen=True)
class Param:
    """One parameter of a family: its default (which also fixes its type) and its meaning."""

    default: int | float | bool | str
    help: str
    low: float | None = None
    high: float | None = None

    def parse(self, value: Any) -> int | float | bool | str:
        """The value as the default's type, within bounds (ValueError saying why not)."""
        kind = type(self.default)
        if kind is bool:
            if isinstance(value, str) and value.lower() in ("true", "false", "yes", "no"):
                return value.lower() in ("true", "yes")
            if not isinstance(value, bool):
                raise ValueError(f"must be true or false, not {value!r}")
            return value
        try:
            if kind is int and isinstance(value, float) and not value.is_integer():
                raise ValueError
            v = kind(value)
        except (TypeError, ValueError):
            raise ValueError(f"must be {'an integer' if kind is int else 'a number'}, "
                             f"not {value!r}") from None
        if isinstance(v, int | float) and not isinstance(v, bool):
            if not math.isfinite(v):
                raise ValueError(f"must be finite, not {value!r}")
            if self.low is not None and v < self.low:
                raise ValueError(f"must be at least {self.low:g}, not {value!r}")
            if self.high is not None and v > self.high:
                raise ValueError(f"must be at most {self.high:g}, not {value!r}")
        return v


@dataclass(frozen=True)
class Family:
    """A generator of missions of one kind and the parameters it takes."""

    name: str
    summary: str
    params: Mapping[str, Param]
    build: Callable[[Rng, Mapping[str, Any], int], Mission]

    def resolve(self, given: Mapping[str, Any], source: str = "--param",
                field: str | None = None) -> dict[str, Any]:
        """Every parameter: the defaults overridden by `given`, checked (InputError naming the
        source and the parameter, under `field` when given)."""
        out = {k: p.default for k, p in self.params.items()}
        for k, v in given.items():
            where = f"{field}.{k}" if field else k
            if k not in self.params:
                raise InputError(source, where, f"family {self.name} has no parameter {k!r} "
                                                f"(known: {', '.join(self.params)})")
            try:
                out[k] = self.params[k].parse(v)
            except ValueError as e:
                raise InputError(source, where, str(e)) from None
        if out.get("system") not in (None, "distributed", "centralized"):
            raise InputError(source, f"{field}.system" if field else "system",
                             f"must be distributed or centralized, not {out['system']!r}")
        return out


def generate(family: str, seed: int, params: Mapping[str, Any] | None = None) -> Mission:
    """A mission of the family for this seed (parameters not given take their defaults)."""
    fam = family_named(family)
    values = fam.resolve(params or {})
    rng = np.random.default_rng([zlib.crc32(fam.name.encode()), seed & 0xFFFFFFFF, seed >> 32])
    return fam.build(rng, values, seed)


def family_named(name: str, source: str = "FAMILY", field: str | None = None) -> Family:
    fam = FAMILIES.get(name)
    if fam is None:
        raise InputError(source, field, f"unknown family {name!r} (known: "
                                        f"{', '.join(FAMILIES)})")
    return fam


# --------------------------------------------------------------------------- shared steps
_COMMON: dict[str, Param] = {
    "robots": Param(6, "team size", 1, 200),
    "failure_rate": Param(0.02, "random robot failures per robot per minute", 0, 60),
    "degradation_rate": Param(0.05, "random skill degradations (to Bad) per robot per minute",
                              0, 60),
    "obstacle_rate": Param(0.5, "unknown obstacles appearing per minute at random free places",
                           0, 60),
    "p_bad": Param(0.1, "probability a skill is in Bad condition (driving: twice this)", 0, 0.5),
    "time_limit": Param(300.0, "the mission's time limit, seconds", 10, 36000),
    "system": Param("distributed", "the MRS set-up: distributed or centralized (R1 controls)"),
}


def _world(v: Mapping[str, Any], skills: int) -> dict[str, Any]:
    """The uncertain world with the family's rates (the world draws the faults from its own
    seeded streams, the same in every policy's run)."""
    p_bad = float(v["p_bad"])
    return {"model": "uncertain", "time_limit": float(v["time_limit"]),
            "conditions": {"p_bad": {"*": p_bad, "driving": min(1.0, 2 * p_bad)}},
            "fault_rates": {"robot_failure": _per_s(v["failure_rate"]),
                            "skill_degradation": _per_s(float(v["degradation_rate"]) / skills),
                            "obstacle": _per_s(v["obstacle_rate"])}}


def _per_s(per_minute: float) -> float:
    return float(f"{float(per_minute) / 60.0:.6g}")


def _battery(rng: Rng) -> float:
    return round(float(rng.uniform(3.05, 3.4)), 2)


def _clear(p: Point, boxes: list[Box], gap: float) -> bool:
    return all(not (b.min[0] - gap <= p[0] <= b.max[0] + gap
                    and b.min[1] - gap <= p[1] <= b.max[1] + gap) for b in boxes)


def _overlaps(a: Box, boxes: list[Box], gap: float) -> bool:
    return any(a.min[0] - gap < b.max[0] and b.min[0] - gap < a.max[0]
               and a.min[1] - gap < b.max[1] and b.min[1] - gap < a.max[1] for b in boxes)


def _random_box(rng: Rng, area: tuple[Point, Point], sizes: list[tuple[float, float]],
                keep_clear: list[Point], boxes: list[Box], gap: float = 1.0) -> Box | None:
    """A box of one of `sizes` (either orientation) inside `area`, away from the points and
    the other boxes; None after 50 tries."""
    (x0, y0), (x1, y1) = area
    for _ in range(50):
        w, h = sizes[int(rng.integers(len(sizes)))]
        if rng.random() < 0.5:
            w, h = h, w
        if x1 - x0 <= w or y1 - y0 <= h:
            return None
        bx = float(rng.integers(int(x0), int(x1 - w) + 1))
        by = float(rng.integers(int(y0), int(y1 - h) + 1))
        box = Box(min=(bx, by), max=(bx + w, by + h))
        if _overlaps(box, boxes, gap) or not all(_clear(p, [box], 2.0) for p in keep_clear):
            continue
        return box
    return None


def _system(values: Mapping[str, Any], robots: list[dict[str, Any]]) -> Any:
    if values["system"] == "centralized":
        return {"kind": "centralized", "controller": robots[0]["id"]}
    return "distributed"


def _reachable(mission: Mission) -> bool:
    """Every task (and its delivery) reachable from every robot's start on the known map:
    every travel cost finite (`travel_seconds`), told from the grid's components."""
    grid = mission_grid(mission)
    if mission.costs or not all(r.speed > 0.0 for r in mission.robots):
        # given costs replace the travel costs, and a robot that cannot move reaches nothing
        return bool(np.all(np.isfinite(travel_seconds(mission, grid, mission.robots,
                                                      mission.tasks))))
    labels = grid.components()

    def label(p: Point) -> int | None:
        """The component of the lattice point a search from `p` starts at (None: there is
        no such search, `p` being off the map or blocked)."""
        try:
            i, j = grid.cell(p)
        except PlanningError:
            return None
        return None if grid.blocked[i, j] else int(labels[i, j])

    # the components a robot's position reaches: those of its cell's corners (a blocked one
    # is alone in its component, so it matches no goal)
    ii, jj, _ = corners(grid, [r.position for r in mission.robots])
    starts = [{int(labels[i, j]) for i, j in zip(ii[k], jj[k], strict=True)}
              for k in range(len(mission.robots))]
    for t in mission.tasks:
        goal = label(t.target)
        if goal is None or not all(goal in reach for reach in starts):
            return False
        if t.deliver_to is not None and label(t.deliver_to) != goal:
            return False
    return True


def _finish(doc: dict[str, Any], build: Callable[[], dict[str, Any]]) -> Mission:
    """Validate; re-draw the layout (same generator, so still a function of the seed) until
    every task can be reached."""
    for _ in range(20):
        mission = Mission.model_validate(doc)
        if _reachable(mission):
            return mission
        doc = build()
    raise ValueError("could not lay out a connected map in 20 tries: fewer obstacles?")


# --------------------------------------------------------------------------- search and rescue
_SAR: dict[str, Param] = {
    "sites": Param(3, "search sites (a detection task each, and a delivery when found)", 1, 100),
    "camera_share": Param(0.5, "share of the robots with a camera (the rest carry an arm)",
                          0, 1),
    "present": Param(0.7, "probability that a site really has a target", 0, 1),
    "gather": Param(True, "a final all:camera gathering task, as Chapter 9's Task 7"),
    "size": Param(50.0, "side of the search area, inches", 20, 1000),
    "obstacles": Param(12, "obstacles on the map", 0, 1000),
    "unknown_obstacles": Param(1, "of which not on the robots' map", 0, 1000),
    **_COMMON,
}


def _search_rescue(rng: Rng, v: Mapping[str, Any], seed: int) -> Mission:
    size = float(v["size"])
    margin = 8.0
    area = ((margin, margin), (margin + size, margin + size))
    side = size + 2 * margin
    n = int(v["robots"])
    n_cam = min(n, max(1 if n > 1 else 0, round(n * float(v["camera_share"]))))

    def border(k: int) -> list[Point]:
        """k distinct lattice points on the ring outside the search area."""
        pts: set[Point] = set()
        while len(pts) < k:
            t = float(rng.uniform(0, 4))
            d = float(rng.uniform(1.0, margin - 2.0))
            s = round(float(rng.uniform(margin, margin + size)))
            p = [(s, d), (side - d, s), (s, side - d), (d, s)][int(t)]
            pts.add((float(round(p[0])), float(round(p[1]))))
        return sorted(pts, key=lambda p: (rng.random(), p))

    def build() -> dict[str, Any]:
        starts = border(n + int(v["sites"]) + 1)
        safe, meet = starts[n:n + int(v["sites"])], starts[-1]
        robots = []
        for i in range(n):
            tool = "camera" if i < n_cam else "arm"
            robots.append({"id": f"R{i + 1}", "skills": ["driving", tool, "sensor"],
                           "battery": _battery(rng), "position": list(starts[i])})
        sites: list[Point] = []
        while len(sites) < int(v["sites"]):
            p = (float(rng.integers(int(margin) + 3, int(margin + size) - 2)),
                 float(rng.integers(int(margin) + 3, int(margin + size) - 2)))
            if all(math.dist(p, q) >= 6.0 for q in sites):
                sites.append(p)
        keep = [*sites, *starts]
        boxes: list[Box] = []
        for _ in range(int(v["obstacles"])):
            box = _random_box(rng, area, [(12.0, 3.0), (6.0, 3.0)], keep, boxes)
            if box is not None:
                boxes.append(box)
        hidden = min(int(v["unknown_obstacles"]), len(boxes))
        obstacles = [{"min": list(b.min), "max": list(b.max), **({"known": False}
                                                                 if i < hidden else {})}
                     for i, b in enumerate(boxes)]
        tasks: list[dict[str, Any]] = []
        for j, p in enumerate(sites, start=1):
            present = bool(rng.random() < float(v["present"]))
            absent = {} if present else {"target_present": False}
            tasks.append({"id": f"detect{j}", "skills": ["driving", "camera", "sensor"],
                          "target": list(p), "work_time": 3.0, "priority": "high", **absent})
            tasks.append({"id": f"deliver{j}", "skills": ["driving", "arm", "sensor"],
                          "target": list(p), "deliver_to": list(safe[j - 1]),
                          "priority": "medium", "release": f"found:detect{j}", **absent})
        if v["gather"] and n_cam:
            tasks.append({"id": "gather", "robots": "all:camera", "skills": ["driving",
                                                                             "camera"],
                          "target": list(meet), "priority": "low", "target_present": False})
        return {"name": f"search_rescue-{seed}", "seed": seed, "cpts": "expert",
                "system": _system(v, robots), "robots": robots, "tasks": tasks,
                "map": {"bounds": [[0, 0], [side, side]], "resolution": 1.0,
                        "obstacles": obstacles},
                "world": _world(v, 3)}

    return _finish(build(), build)


# --------------------------------------------------------------------------- warehouse
_WAREHOUSE: dict[str, Param] = {
    "orders": Param(6, "pick-and-carry orders (a pick at a shelf, carried to a station)", 1,
                    500),
    "scans": Param(2, "inventory scans (camera robots drive to a shelf face)", 0, 500),
    "pair_share": Param(0.5, "share of the scans made by two robots together", 0, 1),
    "arm_share": Param(0.67, "share of the robots with an arm (the rest have a camera)", 0, 1),
    "at_start": Param(0.5, "share of the orders known at the start (the rest arrive)", 0, 1),
    "window": Param(60.0, "seconds over which the other orders arrive", 0, 3600),
    "aisles": Param(3, "rows of shelves", 1, 50),
    "size": Param(60.0, "side of the warehouse floor, inches", 30, 1000),
    "unknown_obstacles": Param(1, "pallets left in the aisles, not on the map", 0, 100),
    **_COMMON,
}


def _warehouse(rng: Rng, v: Mapping[str, Any], seed: int) -> Mission:
    size = float(v["size"])
    n = int(v["robots"])
    n_arm = min(n, max(1, round(n * float(v["arm_share"]))))
    if int(v["scans"]) and n_arm == n and n > 1:
        n_arm = n - 1                      # someone must have the camera
    aisles = int(v["aisles"])
    pitch = (size - 12.0) / aisles
    shelf_depth = min(3.0, pitch / 3)
    dock_y = size - 4.0

    def build() -> dict[str, Any]:
        shelves: list[Box] = []
        faces: list[Point] = []
        for a in range(aisles):
            y = 8.0 + a * pitch + pitch / 2
            for x0, x1 in ((6.0, size / 2 - 3.0), (size / 2 + 3.0, size - 6.0)):
                shelves.append(Box(min=(x0, y), max=(x1, y + shelf_depth)))
                for x in np.arange(x0 + 1.0, x1, 2.0):
                    faces.append((float(x), y - 1.0))
                    faces.append((float(x), y + shelf_depth + 1.0))
        stations = [(float(x), dock_y) for x in np.linspace(8.0, size - 8.0, 3).round()]
        starts: list[Point] = []
        while len(starts) < n:
            p = (float(rng.integers(2, int(size) - 1)), float(rng.integers(1, 5)))
            if p not in starts:
                starts.append(p)
        robots = []
        for i in range(n):
            tool = "arm" if i < n_arm else "camera"
            robots.append({"id": f"R{i + 1}", "skills": ["driving", tool, "sensor"],
                           "battery": _battery(rng), "position": list(starts[i])})
        n_orders, n_scans = int(v["orders"]), int(v["scans"])
        picks = rng.choice(len(faces), size=min(len(faces), n_orders + n_scans),
                           replace=False)
        tasks: list[dict[str, Any]] = []
        known = round(n_orders * float(v["at_start"]))
        for j in range(min(n_orders, len(picks))):
            p = faces[int(picks[j])]
            arrives = round(float(rng.uniform(1.0, max(1.0, float(v["window"])))), 1)
            release = "start" if j < known else f"t={arrives}"
            tasks.append({"id": f"order{j + 1}", "skills": ["driving", "arm", "sensor"],
                          "target": list(p),
                          "deliver_to": list(stations[int(rng.integers(len(stations)))]),
                          "priority": str(rng.choice(["high", "medium", "low"])),
                          "release": release})
        for j in range(n_scans):
            if n_orders + j >= len(picks):
                break
            p = faces[int(picks[n_orders + j])]
            pair = bool(rng.random() < float(v["pair_share"])) and n - n_arm >= 2
            tasks.append({"id": f"scan{j + 1}", "robots": 2 if pair else 1,
                          "skills": ["driving", "camera"],
                          "target": list(p), "work_time": 2.0, "priority": "low",
                          "target_present": False})
        keep = [*faces, *starts, *stations]
        area = ((2.0, 6.0), (size - 2.0, dock_y - 2.0))
        pallets: list[Box] = []
        for _ in range(int(v["unknown_obstacles"])):
            box = _random_box(rng, area, [(2.0, 2.0)], keep, shelves + pallets)
            if box is not None:
                pallets.append(box)
        obstacles = [{"min": list(b.min), "max": list(b.max)} for b in shelves] + [
            {"min": list(b.min), "max": list(b.max), "known": False} for b in pallets]
        return {"name": f"warehouse-{seed}", "seed": seed, "cpts": "expert",
                "system": _system(v, robots), "robots": robots, "tasks": tasks,
                "map": {"bounds": [[0, 0], [size, size]], "resolution": 1.0,
                        "obstacles": obstacles},
                "world": _world(v, 3)}

    return _finish(build(), build)


FAMILIES: dict[str, Family] = {
    "search_rescue": Family("search_rescue", "Chapter 9's search and rescue: detect, deliver "
                            "what is found, gather", _SAR, _search_rescue),
    "warehouse": Family("warehouse", "pick and carry between shelves, orders arriving, "
                        "inventory scans", _WAREHOUSE, _warehouse),
}


# --------------------------------------------------------------------------- the file
_TOP = ("name", "seed", "cpts", "allocation", "rates", "threshold", "system", "world",
        "network", "map", "robots", "tasks", "faults", "costs", "skills")


def mission_yaml(mission: Mission, comment: str = "") -> str:
    """The mission as a readable mission file: one line per robot, task, obstacle and fault."""
    doc = mission.model_dump(mode="json", exclude_defaults=True, exclude={"extra"})
    for key in ("name", "seed", "cpts", "allocation", "rates"):
        doc[key] = getattr(mission, key)
    doc["system"] = mission.system.kind if mission.system.kind == "distributed" and not \
        mission.system.controller else mission.system.model_dump(mode="json",
                                                                 exclude_defaults=True)
    for task, item in zip(mission.tasks, doc.get("tasks", []), strict=True):
        if "robots" in item:
            item["robots"] = task.robots.count or str(task.robots)
        if "release" in item and len(task.release) == 1:
            item["release"] = task.release[0]
    lines = [f"# {ln}".rstrip() for ln in comment.splitlines()]

    def flow(value: Any) -> str:
        text = yaml.safe_dump(value, default_flow_style=True, width=10**6, sort_keys=False)
        return text.strip().removesuffix("...").strip()

    for key in _TOP:
        if key not in doc:
            continue
        value = doc[key]
        if key in ("robots", "tasks", "faults"):
            lines.append(f"{key}:")
            lines += [f"  - {flow(item)}" for item in value]
        elif key == "map":
            lines.append("map:")
            for k, item in value.items():
                if k == "obstacles":
                    lines.append("  obstacles:")
                    lines += [f"    - {flow(b)}" for b in item]
                else:
                    lines.append(f"  {k}: {flow(item)}")
        else:
            lines.append(f"{key}: {flow(value)}")
    return "\n".join(lines) + "\n"
