"""Policies: which allocator picks the allocation and which rate model the robots bid with.

A mission names both (`allocation:` and `rates:`); a campaign compares them on the same missions.
The rate models are what isolates the networks' value from the solver's: `networks` (the task
networks with the mission's table set, the thesis's method), `cost` (a cost-based dispatcher
written as a score the same allocator maximises: the fastest capable robot wins) and `random`.
A researcher's own allocator or rate model plugs in by import path, `package.module:function`,
against the same interfaces the shipped ones have (docs/evaluation.md):

* an allocator is `solve(problem: AllocationProblem, *, seed, time_limit) -> Allocation`, the
  signature of every solver in `bnmrta.allocation.SOLVERS`;
* a rate model is `model(query: RateQuery) -> sequence of floats in [0, 1]`, one per task of
  `query.tasks`, for the one robot `query.robot`.

>>> allocator("greedy").__module__, rate_model("cost").__name__
('bnmrta.allocation.greedy', 'cost_rates')
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from bnmrta.allocation import SOLVERS, Solver
from bnmrta.core.domain import ALLOCATORS, RATE_MODELS, Mission, Robot, Task
from bnmrta.core.inference import RateMemo, success_rate_matrix
from bnmrta.core.tables import FloatArray, TableSet
from bnmrta.errors import InputError


@dataclass(frozen=True)
class RateQuery:
    """What one robot knows when it bids: itself as the networks see it (pose, battery, skill
    conditions, failures), the announced tasks, its cost D for each (seconds, `inf` when it
    cannot reach the task), the mission and its table set."""

    mission: Mission
    robot: Robot
    tasks: tuple[Task, ...]
    travel: FloatArray
    tables: TableSet


RateModel = Callable[[RateQuery], Sequence[float] | FloatArray]


def networks_rates(q: RateQuery) -> FloatArray:
    """The thesis's bid: P(C=Yes, H=Yes | evidence) from the task networks (Eq. 6.1-6.3)."""
    out: FloatArray = success_rate_matrix([q.robot], list(q.tasks), q.tables,
                                          q.travel[None, :])[0]
    return out


def score_floor(threshold: float) -> float:
    """The least score `cost` and `random` give a capable robot: just above Rule III's
    threshold, so that eligibility depends on capability alone, never on distance."""
    return min(1.0, threshold + 0.01)


def cost_horizon(mission: Mission) -> float:
    """Seconds over which the cost score falls from 1 to its floor: twice around the map's
    bounds at the slowest robot's speed, plus the longest work time (costs beyond it get the
    floor). Linear in D below it, so maximising Eq. 6.8 minimises the team's total travel."""
    if mission.map is not None:
        (x0, y0), (x1, y1) = mission.map.bounds
    else:
        points = [r.position for r in mission.robots] + [t.target for t in mission.tasks]
        x0, x1 = min(p[0] for p in points), max(p[0] for p in points)
        y0, y1 = min(p[1] for p in points), max(p[1] for p in points)
    slowest = min(r.speed for r in mission.robots)
    work = max((t.work_time for t in mission.tasks), default=0.0)
    return max(1.0, 4.0 * ((x1 - x0) + (y1 - y0)) / slowest + work)


def capable(robot: Robot, tasks: Sequence[Task]) -> np.ndarray[tuple[int], np.dtype[np.bool_]]:
    """Whether the robot is working and has every skill of each task in working order (what a
    dispatcher knows: its capability list and reported failures, not the skills' condition)."""
    ok = [robot.working and all(s in robot.skills and not robot.skill_failed(s)
                                for s in t.skills) for t in tasks]
    return np.array(ok, dtype=np.bool_)


def cost_rates(q: RateQuery) -> FloatArray:
    """A cost-based dispatcher: floor + (1 - floor) (1 - D / horizon) for a capable robot that
    can reach the task, 0 otherwise. The allocator's rules still come first (most tasks, most
    robots), then the least total travel time wins."""
    floor = score_floor(q.mission.threshold)
    travel = np.asarray(q.travel, dtype=np.float64)
    reach = np.isfinite(travel)
    frac = np.clip(1.0 - np.where(reach, travel, 0.0) / cost_horizon(q.mission), 0.0, 1.0)
    out: FloatArray = np.where(capable(q.robot, q.tasks) & reach,
                               floor + (1.0 - floor) * frac, 0.0)
    return out


def random_rates(q: RateQuery) -> FloatArray:
    """A random preference: for a capable robot that can reach the task, a score uniform
    between the floor and 1, drawn once per mission seed, robot and task (the same in every
    MRTA process, so the random policy does not churn); 0 otherwise."""
    floor = score_floor(q.mission.threshold)
    rid = zlib.crc32(q.robot.id.encode())
    draws = np.array([np.random.default_rng(
        [q.mission.seed & 0xFFFFFFFF, rid, zlib.crc32(t.id.encode())]).uniform(floor, 1.0)
        for t in q.tasks])
    able = capable(q.robot, q.tasks) & np.isfinite(np.asarray(q.travel, dtype=np.float64))
    out: FloatArray = np.where(able, draws, 0.0)
    return out


SHIPPED_RATE_MODELS: dict[str, RateModel] = {
    "networks": networks_rates, "cost": cost_rates, "random": random_rates}
assert tuple(SHIPPED_RATE_MODELS) == RATE_MODELS
assert all(name in SOLVERS for name in ALLOCATORS)


def load_plugin(spec: str) -> Callable[..., object]:
    """The callable `package.module:function` names (a module installed or in the current
    folder); ValueError saying why it cannot be had."""
    module, _, attr = spec.partition(":")
    here = os.getcwd()
    if here not in sys.path:
        sys.path.append(here)
    try:
        mod = importlib.import_module(module)
    except Exception as e:     # an import error, or the plug-in's own module failing
        raise ValueError(f"cannot import {module!r}: {e}") from None
    fn = getattr(mod, attr, None)
    if not callable(fn):
        raise ValueError(f"module {module!r} has no function {attr!r}")
    return fn  # type: ignore[no-any-return]


@functools.lru_cache(maxsize=64)
def allocator(name: str) -> Solver:
    """The allocator a mission's `allocation:` names (shipped or plug-in)."""
    if name in ALLOCATORS:
        return SOLVERS[name]
    return load_plugin(name)  # type: ignore[return-value]


@functools.lru_cache(maxsize=64)
def rate_model(name: str) -> RateModel:
    """The rate model a mission's `rates:` names (shipped or plug-in)."""
    if name in SHIPPED_RATE_MODELS:
        return SHIPPED_RATE_MODELS[name]
    return load_plugin(name)  # type: ignore[return-value]


def check_policies(mission: Mission, source: str, prefix: str = "") -> None:
    """Load the mission's plug-ins now, so a bad one is one line naming the file and field
    before anything runs (shipped names are checked by the mission's own validation)."""
    for field, load in (("allocation", allocator), ("rates", rate_model)):
        try:
            load(getattr(mission, field))
        except ValueError as e:
            raise InputError(source, prefix + field, str(e)) from None


def robot_rates(mission: Mission, robot: Robot, tasks: Sequence[Task], travel: FloatArray,
                tables: TableSet, memo: RateMemo | None = None) -> FloatArray:
    """One robot's bids under the mission's rate model, checked: one number in [0, 1] per task
    (a plug-in returning anything else is an error naming it). `memo` (of `tables`) answers
    for the `networks` model with the very floats it computes, remembered."""
    model = rate_model(mission.rates)
    if model is networks_rates and memo is not None and memo.tables is tables:
        return memo.row(robot, tasks, travel)
    raw = model(RateQuery(mission, robot, tuple(tasks), travel, tables))
    rates = np.asarray(raw, dtype=np.float64)
    if rates.shape != (len(tasks),) or not np.all(np.isfinite(rates)) or np.any(
            (rates < 0.0) | (rates > 1.0)):
        raise ValueError(f"rate model {mission.rates!r} must return {len(tasks)} numbers in "
                         f"[0, 1], not {raw!r}")
    return rates
