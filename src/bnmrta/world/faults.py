"""Scheduling what the mission says will go wrong: its `faults:` and its late obstacles.

Each fault is one timer on the runtime's clock, set when the world is built, so a fault happens at
its mission time whatever the agents do. The world only changes its true state and logs it; the
robots learn of it through their hardware (a failed robot's calls fail, a degraded skill's
self-test reports its condition, a new obstacle shows up in range scans). Of a `crash` (the
robot's computer dies) the world does the body's part, stopping it; the runner kills the
robot's agents (`bnmrta.mission.simulate`) or its process (`bnmrta.mission.world_process`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from bnmrta.core.domain import Fault, Mission

if TYPE_CHECKING:
    from bnmrta.world.sim import Obstacle, World


def apply_fault(world: World, fault: Fault) -> None:
    """Change the world's true state as the fault says (now)."""
    if fault.kind == "robot_failure" and fault.robot is not None:
        world.fail_robot(fault.robot)
    elif (fault.kind == "skill_degradation" and fault.robot is not None
          and fault.skill is not None and fault.condition is not None):
        world.degrade_skill(fault.robot, fault.skill, fault.condition)
    elif fault.kind == "obstacle" and fault.obstacle is not None:
        world.add_obstacle(fault.obstacle)
    elif fault.kind == "crash" and fault.robot is not None:
        world.stop(fault.robot)     # its computer died: the body stops where it is


def schedule(world: World, mission: Mission) -> None:
    """Set a timer for every fault and for every map obstacle with `appears_at` > 0."""
    now = world.clock.now()
    for f in mission.faults:
        world.clock.call_later(max(f.at - now, 0.0), _fault_cb(world, f))
    for ob in world.obstacles:
        if not ob.active:
            world.clock.call_later(max(ob.box.appears_at - now, 0.0), _appear_cb(world, ob))


def _fault_cb(world: World, fault: Fault) -> Callable[[], None]:
    return lambda: apply_fault(world, fault)


def _appear_cb(world: World, ob: Obstacle) -> Callable[[], None]:
    return lambda: world.activate(ob)
