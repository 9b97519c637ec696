"""Scheduling what goes wrong: the mission's `faults:`, its late obstacles, and random faults.

Each fault is one timer on the runtime's clock, set when the world is built, so a fault happens at
its mission time whatever the agents do. The world only changes its true state and logs it; the
robots learn of it through their hardware (a failed robot's calls fail, a degraded skill's uses
fail more often, a new obstacle shows up in range scans). Of a `crash` (the robot's computer
dies) the world does the body's part, stopping it; the runner kills the robot's agents
(`bnmrta.mission.simulate`) or its process (`bnmrta.mission.world_process`).

In the uncertain world faults also arrive at random (`world.fault_rates`), as Poisson processes
per second of mission time: a robot failure per robot, a degradation (the condition becomes Bad)
per robot and skill, an unknown obstacle per mission, placed at a random free place of the map.
They are drawn once, when the world is built, up to the mission's time limit, each process from
its own stream (`bnmrta.world.streams`), so they do not depend on what the agents do.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from bnmrta.core.domain import Box, Fault, Mission, Point
from bnmrta.world.geometry import contains
from bnmrta.world.grid import mission_grid
from bnmrta.world.streams import Streams

if TYPE_CHECKING:
    from bnmrta.world.sim import Obstacle, World

#: Tries at placing one random obstacle before giving it up (the map may be too full).
PLACEMENT_TRIES = 100


def apply_fault(world: World, fault: Fault, source: str = "fault") -> None:
    """Change the world's true state as the fault says (now); `source` is fault or random."""
    if fault.kind == "robot_failure" and fault.robot is not None:
        world.fail_robot(fault.robot, reason=source)
    elif (fault.kind == "skill_degradation" and fault.robot is not None
          and fault.skill is not None and fault.condition is not None):
        world.degrade_skill(fault.robot, fault.skill, fault.condition, source=source)
    elif fault.kind == "obstacle" and fault.obstacle is not None:
        world.add_obstacle(fault.obstacle, source=source)
    elif fault.kind == "crash" and fault.robot is not None:
        world.stop(fault.robot)     # its computer died: the body stops where it is


def schedule(world: World, mission: Mission) -> None:
    """Set a timer for every fault and for every map obstacle with `appears_at` > 0."""
    now = world.clock.now()
    for f in mission.faults:
        world.clock.call_later(max(f.at - now, 0.0), _fault_cb(world, f, "fault"))
    for ob in world.obstacles:
        if not ob.active:
            world.clock.call_later(max(ob.box.appears_at - now, 0.0), _appear_cb(world, ob))


def schedule_random(world: World, mission: Mission) -> list[Fault]:
    """Set a timer for every random fault of the mission (`random_faults`); returns them."""
    now = world.clock.now()
    faults = random_faults(mission, world.streams)
    for f in faults:
        world.clock.call_later(max(f.at - now, 0.0), _fault_cb(world, f, "random"))
    return faults


def random_faults(mission: Mission, streams: Streams) -> list[Fault]:
    """The faults that arrive at random before the mission's time limit, in time order.

    A robot fails once at most, so only its first failure is drawn; every degradation of a
    skill is (a scripted fault may have made it Good again in between).

    >>> from bnmrta.core.domain import Mission
    >>> m = Mission.model_validate({"robots": [{"id": "R1", "skills": ["driving"],
    ...     "battery": 3.3, "position": [0, 0]}], "tasks": [{"id": "T1", "skills": ["driving"],
    ...     "target": [5, 0]}], "world": {"model": "uncertain", "time_limit": 100,
    ...     "fault_rates": {"robot_failure": 0.05}}})
    >>> [(f.kind, f.robot, round(f.at, 2)) for f in random_faults(m, Streams(0))]
    [('robot_failure', 'R1', 2.36)]
    """
    rates = mission.world.fault_rates
    horizon = mission.world.time_limit
    out: list[Fault] = []
    for r in mission.robots:
        if rates.robot_failure > 0.0:
            t = float(streams.get("fault", "robot_failure", r.id).exponential(
                1.0 / rates.robot_failure))
            if t < horizon:
                out.append(Fault(at=t, kind="robot_failure", robot=r.id))
        if rates.skill_degradation > 0.0:
            for s in r.skills:
                g = streams.get("fault", "skill_degradation", r.id, s)
                out.extend(Fault(at=t, kind="skill_degradation", robot=r.id, skill=s,
                                 condition=0.0)
                           for t in _arrivals(g.exponential, rates.skill_degradation, horizon))
    if rates.obstacle > 0.0:
        out.extend(_random_obstacles(mission, streams, horizon))
    return sorted(out, key=lambda f: f.at)


def _arrivals(exponential: Callable[[float], float], rate: float,
              horizon: float) -> list[float]:
    """The arrival times of a Poisson process of `rate` before `horizon`."""
    out: list[float] = []
    t = float(exponential(1.0 / rate))
    while t < horizon:
        out.append(t)
        t += float(exponential(1.0 / rate))
    return out


def _random_obstacles(mission: Mission, streams: Streams, horizon: float) -> list[Fault]:
    """Unknown obstacles at random free places: inside the map, clear of every obstacle of the
    mission and of earlier random ones, and at least one grid cell away from every robot's
    start, task point and delivery point, those of scheduled additions too (what is free does
    not depend on the agents)."""
    rates = mission.world.fault_rates
    g = streams.get("fault", "obstacle")
    grid = mission_grid(mission)
    (x0, y0), (x1, y1) = grid.spec.bounds
    w, h = rates.obstacle_size
    margin = grid.spec.resolution
    taken: list[Box] = list(mission.map.obstacles) if mission.map is not None else []
    taken += [f.obstacle for f in mission.faults if f.obstacle is not None]
    tasks = mission.tasks + mission.scheduled_tasks
    keep: list[Point] = [r.position for r in mission.robots]
    keep += [t.target for t in tasks]
    keep += [t.deliver_to for t in tasks if t.deliver_to is not None]
    out: list[Fault] = []
    for t in _arrivals(g.exponential, rates.obstacle, horizon):
        for _ in range(PLACEMENT_TRIES):
            x = x0 + float(g.random()) * max(x1 - x0 - w, 0.0)
            y = y0 + float(g.random()) * max(y1 - y0 - h, 0.0)
            box = Box(min=(x, y), max=(x + w, y + h), known=False)
            if not any(_overlap(box, b) for b in taken) and not any(
                    contains(box, p, margin) for p in keep):
                taken.append(box)
                out.append(Fault(at=t, kind="obstacle", obstacle=box))
                break
    return out


def _overlap(a: Box, b: Box) -> bool:
    return (a.min[0] <= b.max[0] and b.min[0] <= a.max[0]
            and a.min[1] <= b.max[1] and b.min[1] <= a.max[1])


def _fault_cb(world: World, fault: Fault, source: str) -> Callable[[], None]:
    return lambda: apply_fault(world, fault, source)


def _appear_cb(world: World, ob: Obstacle) -> Callable[[], None]:
    return lambda: world.activate(ob)
