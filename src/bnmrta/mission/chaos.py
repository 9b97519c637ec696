"""Chaos campaigns: many simulated runs under random networks and faults, each checked.

A `Scenario` is a mission (a shipped one or `generate.random_mission`), a network (drop,
duplicate, jitter and delay, alone or together), up to two faults (a computer crash of the
auctioneer, of a team leader, of the holder of a multi-robot task or of any robot; a robot
failure; a dead skill; an obstacle near a task's point or across a robot's way) and a seed.
`draw` makes one from a `random.Random`, so a campaign is a function of its seed. `run` runs it
and checks what every run must keep (`Outcome.problems`):

- it ended by its time limit, and not in an event storm (`mission.simulate.EventBudget`);
- its memory stayed bounded (the peak of `tracemalloc` when measured, under `MEMORY_LIMIT`);
- the invariants held: no robot on two tasks, no task over its team, none done twice;
- every task that can still be done was done (`owed`).

A task *can still be done* at the end of a run when enough robots whose computer and body still
work (no crash, no failure) have every skill it needs (none failed or degraded to 0; for
`all:SKILL`, every such robot), its point
(and its delivery point) can be reached from where they stand on the true map with every
obstacle that appeared, and, for a delivery, its target still lies at its point (a carry stopped
halfway drops it elsewhere). It is *owed* when it was released, or when everything its release
waits on was done (a `found:` condition with its target found), and it can still be done; in a
centralized set-up whose controller's computer died nothing is owed any more (it is the only
auctioneer there is, by the thesis's design).

>>> import random
>>> s = draw(random.Random(1), [])
>>> s.mission.name.startswith("random-"), len(s.faults) <= 2
(True, True)
"""

from __future__ import annotations

import math
import random
import time
import tracemalloc
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from bnmrta.agents.information import release_ready
from bnmrta.agents.settings import release_conditions_of
from bnmrta.core.domain import Box, Fault, MapSpec, Mission, NetworkSpec, Point, Task
from bnmrta.mission.generate import random_mission
from bnmrta.mission.result import MissionResult
from bnmrta.mission.simulate import run_mission
from bnmrta.world.grid import mission_grid
from bnmrta.world.travel import travel_seconds

#: a run whose traced peak passes this has unbounded memory (the shipped missions need ~5 MB)
MEMORY_LIMIT = 256 * 2**20
#: simulated seconds a campaign's mission may take, and without progress before it stalls
TIME_LIMIT = 900.0
STALL_LIMIT = 150.0
#: the simulated world's reach (inches): how close a target must be to a task's point
REACH = 3.0

NETWORKS = ("clean", "duplicate", "drop", "lossy", "jitter", "delay", "heavy")
CRASHES = ("auctioneer", "leader", "holder", "any")


@dataclass(frozen=True)
class Scenario:
    """One run of a campaign: the mission with its network and faults, and the seed."""

    mission: Mission
    seed: int
    network: str
    faults: tuple[str, ...]

    @property
    def label(self) -> str:
        default = NetworkSpec()
        net = ", ".join(f"{k} {v:.3g}" for k, v in self.mission.network.model_dump().items()
                        if v != getattr(default, k))
        return (f"{self.mission.name} ({self.mission.system.kind}) seed {self.seed}, "
                f"{self.network} [{net}], faults [{'; '.join(self.faults)}]")


@dataclass
class Outcome:
    """What one run did, and what it broke (`problems`, empty when it kept everything)."""

    scenario: Scenario
    verdict: str
    success: bool
    end_time: float
    wall: float
    peak: int | None
    violations: list[str]
    owed: list[str]
    processes: int
    events: int
    problems: list[str] = field(default_factory=list)


def draw(rng: random.Random, shipped: Sequence[Mission], generated: float = 0.5) -> Scenario:
    """A random scenario: a shipped mission (or, with probability `generated` or when none is
    given, a generated one), a network profile, 0-2 faults, a seed."""
    seed = rng.randrange(10_000)
    if shipped and rng.random() >= generated:
        base = rng.choice(list(shipped))
    else:
        base = random_mission(rng.randrange(100_000))
    base = base.model_copy(update={"world": base.world.model_copy(
        update={"time_limit": min(base.world.time_limit, TIME_LIMIT)})})
    kind = rng.choice(NETWORKS)
    mission = base.model_copy(update={"network": _network(rng, kind)})
    faults: list[Fault] = []
    labels: list[str] = []
    for _ in range(rng.choice((0, 1, 1, 2))):
        fault, label = _fault(rng, mission, seed)
        faults.append(fault)
        labels.append(label)
    mission = mission.model_copy(update={"faults": tuple(sorted(faults, key=lambda f: f.at))})
    return Scenario(mission, seed, kind, tuple(labels))


def _network(rng: random.Random, kind: str) -> NetworkSpec:
    u = rng.uniform
    spec: dict[str, float] = {
        "clean": {},
        "duplicate": {"duplicate": u(0.05, 0.6)},
        "drop": {"drop": u(0.05, 0.5)},
        "lossy": {"drop": u(0.05, 0.3), "duplicate": u(0.0, 0.3), "jitter": u(0.0, 0.1)},
        "jitter": {"jitter": u(0.05, 0.5)},
        "delay": {"delay": u(0.01, 0.2), "jitter": u(0.0, 0.5)},
        "heavy": {"drop": 0.5, "duplicate": 0.2, "jitter": 0.3},
    }[kind]
    return NetworkSpec(**spec)


def _fault(rng: random.Random, m: Mission, seed: int) -> tuple[Fault, str]:
    at = round(rng.uniform(0.5, 30.0), 2)
    roll = rng.random()
    ids = [r.id for r in m.robots]
    if roll < 0.45:
        who = rng.choice(CRASHES)
        rid = _crash_target(rng, m, who, at, seed)
        return Fault(at=at, kind="crash", robot=rid), f"crash {who} {rid} at {at:g} s"
    if roll < 0.6:
        rid = rng.choice(ids)
        return Fault(at=at, kind="robot_failure", robot=rid), f"failure {rid} at {at:g} s"
    if roll < 0.7:
        robot = rng.choice(m.robots)
        skill = rng.choice([s for s in robot.skills if s != "driving"] or ["driving"])
        return (Fault(at=at, kind="skill_degradation", robot=robot.id, skill=skill,
                      condition=0.0), f"{skill} of {robot.id} dead at {at:g} s")
    box = _box(rng, m)
    return (Fault(at=at, kind="obstacle", obstacle=box),
            f"obstacle {list(box.min)}-{list(box.max)} at {at:g} s")


def _crash_target(rng: random.Random, m: Mission, who: str, at: float, seed: int) -> str:
    """The robot a crash hits: the first auctioneer, a team leader, a robot executing a
    multi-robot task at `at` in this very run (a run up to `at` tells), or any robot."""
    sysk = m.system
    order = [r.id for r in m.robots]
    if who == "auctioneer":
        if sysk.controller is not None:
            return sysk.controller
        return min(sysk.leaders.values(), key=order.index) if sysk.leaders else order[0]
    if who == "leader" and sysk.leaders:
        return rng.choice(sorted(sysk.leaders.values()))
    if who == "holder":
        upto = run_mission(m, seed=seed, until=at)
        doing: dict[str, str] = {}
        for e in upto.events:
            if e["kind"] == "task_started":
                doing[str(e["robot"])] = str(e["task"])
            elif e["kind"] in ("robot_done", "task_abandoned", "task_failed"):
                doing.pop(str(e.get("robot")), None)
        multi = sorted(r for r, t in doing.items() if m.task(t).is_multi)
        if multi:
            return rng.choice(multi)
    return rng.choice([r.id for r in m.robots])


def _box(rng: random.Random, m: Mission) -> Box:
    """A 2-5 in box at a task's point, or between a robot and a task (across its way)."""
    t = rng.choice(m.tasks)
    if rng.random() < 0.5:
        c = t.target
    else:
        r = rng.choice(m.robots).position
        f = rng.uniform(0.3, 0.7)
        c = (r[0] + f * (t.target[0] - r[0]), r[1] + f * (t.target[1] - r[1]))
    w, h = rng.uniform(2.0, 5.0), rng.uniform(2.0, 5.0)
    x0, y0 = round(c[0] - w / 2, 1), round(c[1] - h / 2, 1)
    return Box(min=(x0, y0), max=(round(x0 + w, 1), round(y0 + h, 1)), known=False)


# ---------------------------------------------------------------------------------- a run
def run(scenario: Scenario, *, memory: bool = False) -> Outcome:
    """Run a scenario (tracing its memory when `memory`) and check it."""
    if memory:
        tracemalloc.start()
    t0 = time.perf_counter()
    try:
        r = run_mission(scenario.mission, seed=scenario.seed, stall_limit=STALL_LIMIT)
        wall = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1] if memory else None
    finally:
        if memory:
            tracemalloc.stop()
    out = Outcome(scenario, r.verdict, r.success, r.end_time, wall, peak, list(r.violations),
                  owed(r), len(r.processes), r.events_run)
    out.problems = _problems(out, scenario.mission)
    return out


def _problems(o: Outcome, m: Mission) -> list[str]:
    out = [f"invariant: {v}" for v in o.violations]
    if o.end_time > m.world.time_limit + 1e-6:
        out.append(f"ran past its time limit: {o.end_time:.1f} s")
    if o.verdict.startswith("event storm"):
        out.append(o.verdict)
    if o.peak is not None and o.peak > MEMORY_LIMIT:
        out.append(f"memory: {o.peak / 2**20:.0f} MiB traced")
    if o.owed:
        out.append(f"tasks that can still be done, not done: {', '.join(o.owed)}")
    return out


# ---------------------------------------------------------------------------------- the oracle
def owed(r: MissionResult) -> list[str]:
    """The tasks a run owed and did not do (module docstring)."""
    m = r.mission
    dead = _dead_robots(r)
    if m.system.controller is not None and m.system.controller in _crashed(r):
        return []       # a centralized team's only auctioneer died: nothing is allocated now
    lost = _lost_targets(r)
    grid = _true_grid(r)
    plain = m.model_copy(update={"costs": {}})
    where = _final_positions(r)
    out = []
    for t in m.tasks:
        if t.id in r.completed or not (t.id in r.released or _waits_on_done(r, t)):
            continue
        if t.id in lost:
            continue
        able = [rb for rb in m.robots if rb.id not in dead
                and all(s in rb.skills and s not in _dead_skills(r, rb.id) for s in t.skills)]
        need = t.robots.count or len(able)      # all:SKILL takes every one of them
        if not able or len(able) < need:
            continue
        robots = [rb.model_copy(update={"position": where.get(rb.id, rb.position)})
                  for rb in able]
        try:                         # the planner's way, not the start costs of the file
            cost = travel_seconds(plain, grid, robots, [t])[:, 0]
        except ValueError:           # its point lies in an obstacle
            continue
        if sum(1 for c in cost if math.isfinite(c)) >= need:
            out.append(t.id)
    return out


def _waits_on_done(r: MissionResult, task: Task) -> bool:
    """Is everything the task's release waits on done by the end of the run (the agents' own
    rule, `information.release_ready`, on what the run did)?"""
    states: dict[str, tuple[str, bool | None]] = {
        t.id: ("completed" if t.id in r.completed else
               "released" if t.id in r.released else "pending", r.found.get(t.id))
        for t in r.mission.tasks}
    return release_ready(release_conditions_of(task), states, r.end_time)


def _crashed(r: MissionResult) -> set[str]:
    return {str(e["robot"]) for e in r.events if e["kind"] == "node_crashed"}


def _dead_robots(r: MissionResult) -> set[str]:
    return {str(e["robot"]) for e in r.events
            if e["kind"] in ("node_crashed", "robot_failure") and e.get("robot")}


def _dead_skills(r: MissionResult, rid: str) -> set[str]:
    dead = {s for s in r.mission.robot(rid).failed_skills}
    for e in r.events:
        if e["kind"] == "skill_degradation" and e.get("robot") == rid and \
                float(e.get("condition", 1.0)) <= 0.0:
            dead.add(str(e["skill"]))
    return dead


def _lost_targets(r: MissionResult) -> set[str]:
    """Delivery tasks whose target no longer lies at their point (dropped elsewhere)."""
    m = r.mission
    first: dict[Point, str] = {}
    for t in m.tasks:
        first.setdefault((float(t.target[0]), float(t.target[1])), t.id)
    last: dict[str, Point] = {}
    for e in r.events:
        if e["kind"] in ("target_dropped", "target_moved"):
            last[str(e["target"])] = (float(e["x"]), float(e["y"]))
    out = set()
    for t in m.tasks:
        name = first[(float(t.target[0]), float(t.target[1]))]
        if t.deliver_to is not None and name in last and \
                math.dist(last[name], t.target) > REACH:
            out.add(t.id)
    return out


def _final_positions(r: MissionResult) -> dict[str, Point]:
    out: dict[str, Point] = {}
    for _, rid, x, y in r.trajectory:
        out[rid] = (x, y)
    return out


def _true_grid(r: MissionResult) -> Any:
    """The planner's grid of the true map at the end: every obstacle that appeared, known."""
    m = r.mission
    boxes = [b.model_copy(update={"known": True, "appears_at": 0.0})
             for b in (m.map.obstacles if m.map is not None else ())
             if b.appears_at <= r.end_time]
    boxes += [f.obstacle.model_copy(update={"known": True, "appears_at": 0.0})
              for f in m.faults if f.kind == "obstacle" and f.obstacle is not None
              and f.at <= r.end_time]
    base = mission_grid(m)
    spec = MapSpec(bounds=base.spec.bounds, resolution=base.spec.resolution,
                   obstacles=tuple(boxes))
    return mission_grid(m.model_copy(update={"map": spec}))


def summary(outcomes: Sequence[Outcome]) -> dict[str, Any]:
    """Counts of a campaign: runs, faults injected by kind, network profiles, problems, and
    the worst wall time and traced memory."""
    faults: dict[str, int] = {}
    for o in outcomes:
        for f in o.scenario.mission.faults:
            faults[f.kind] = faults.get(f.kind, 0) + 1
    nets: dict[str, int] = {}
    for o in outcomes:
        nets[o.scenario.network] = nets.get(o.scenario.network, 0) + 1
    peaks = [o.peak for o in outcomes if o.peak is not None]
    return {"runs": len(outcomes), "faults": faults, "networks": nets,
            "kinds": sorted({o.scenario.mission.system.kind for o in outcomes}),
            "missions": len({o.scenario.mission.name for o in outcomes}),
            "failed": [o for o in outcomes if o.problems],
            "incomplete": sum(1 for o in outcomes if not o.success),
            "worst_wall": max((o.wall for o in outcomes), default=0.0),
            "worst_peak": max(peaks, default=None), "traced": len(peaks),
            "worst_end": max((o.end_time for o in outcomes), default=0.0)}
