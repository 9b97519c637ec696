"""Random small missions, for campaigns that should not only run the thesis's scenarios.

`random_mission(seed)` draws a team of 3-7 robots and 3-7 tasks on the thesis's 60 x 60 in
area, with a few known obstacles, in one of the three set-ups. Every task can be done by the team
as drawn: its skills are ones some robots have (enough of them for its team size), its point and
delivery point are free and reachable, releases wait on earlier tasks only. The same seed gives
the same mission.

>>> m = random_mission(3)
>>> m == random_mission(3), 3 <= len(m.robots) <= 7, m.system.kind in (
...     "centralized", "decentralized", "distributed")
(True, True, True)
"""

from __future__ import annotations

import random

from bnmrta.core.domain import (
    Box,
    MapSpec,
    Mission,
    Point,
    Robot,
    RobotType,
    SystemSpec,
    Task,
    WorldSpec,
)
from bnmrta.world.grid import Grid

BOUNDS: tuple[Point, Point] = ((-30.0, -30.0), (30.0, 30.0))
TOOLS = ("camera", "arm")


def random_mission(seed: int, *, robots: tuple[int, int] = (3, 7),
                   tasks: tuple[int, int] = (3, 7), time_limit: float = 900.0) -> Mission:
    """A random mission (module docstring); `robots` and `tasks` bound the counts."""
    rng = random.Random(seed)
    obstacles = _obstacles(rng)
    grid = Grid(MapSpec(bounds=BOUNDS, obstacles=obstacles))
    used: list[Point] = []
    team = _robots(rng, rng.randint(*robots), grid, used)
    work = _tasks(rng, rng.randint(*tasks), team, grid, used)
    system = _system(rng, team)
    if system.kind == "centralized":
        team[0] = team[0].model_copy(update={"type": RobotType.MT, "other_tasks": 1})
    return Mission(name=f"random-{seed}", robots=tuple(team), tasks=tuple(work),
                   map=MapSpec(bounds=BOUNDS, obstacles=obstacles), system=system,
                   cpts="expert", world=WorldSpec(time_limit=time_limit), seed=seed)


def _obstacles(rng: random.Random) -> tuple[Box, ...]:
    out = []
    for _ in range(rng.randint(0, 3)):
        x, y = rng.randint(-24, 20), rng.randint(-24, 20)
        out.append(Box(min=(float(x), float(y)),
                       max=(float(x + rng.randint(2, 6)), float(y + rng.randint(2, 6)))))
    return tuple(out)


def _free_point(rng: random.Random, grid: Grid, used: list[Point]) -> Point:
    """A lattice point off every obstacle, at least 4 in from the others drawn, connected to
    the centre of the map (so everything drawn can reach everything else)."""
    centre = grid.distance_field(_centre(grid))
    while True:
        p = (float(rng.randint(-26, 26)), float(rng.randint(-26, 26)))
        if grid.is_free(p) and centre[grid.cell(p)] < float("inf") and all(
                abs(p[0] - q[0]) + abs(p[1] - q[1]) >= 4.0 for q in used):
            used.append(p)
            return p


def _centre(grid: Grid) -> Point:
    for r in range(30):
        for p in ((float(r), 0.0), (0.0, float(r)), (-float(r), 0.0), (0.0, -float(r))):
            if grid.is_free(p):
                return p
    raise ValueError("no free point near the centre")  # pragma: no cover - at most 3 boxes


def _robots(rng: random.Random, n: int, grid: Grid, used: list[Point]) -> list[Robot]:
    out = []
    for i in range(n):
        skills = ["driving", TOOLS[i % 2]]          # both tools in every team of 2 or more
        if rng.random() < 0.4:
            skills.append("sensor")
        out.append(Robot(id=f"R{i + 1}", skills=tuple(skills),
                         battery=round(rng.uniform(3.05, 3.35), 2),
                         position=_free_point(rng, grid, used)))
    return out


def _tasks(rng: random.Random, m: int, team: list[Robot], grid: Grid,
           used: list[Point]) -> list[Task]:
    out: list[Task] = []
    for j in range(m):
        tool = rng.choice([t for t in TOOLS if any(t in r.skills for r in team)])
        able = sum(1 for r in team if tool in r.skills)
        size = 2 if able >= 2 and rng.random() < 0.3 else 1
        roll = rng.random()
        release: tuple[str, ...] = ("start",)
        if roll < 0.25:
            release = (f"t={rng.randint(2, 15)}",)
        elif roll < 0.5 and out:
            release = (f"completed:{rng.choice(out).id}",)
        deliver = _free_point(rng, grid, used) if tool == "arm" and size == 1 \
            and rng.random() < 0.3 else None
        out.append(Task(id=f"T{j + 1}", robots=size, skills=("driving", tool),
                        target=_free_point(rng, grid, used), deliver_to=deliver,
                        priority=rng.choice(("high", "medium", "low")), release=release))
    return out


def _system(rng: random.Random, team: list[Robot]) -> SystemSpec:
    kind = rng.choice(("centralized", "decentralized", "distributed"))
    ids = [r.id for r in team]
    if kind == "centralized":
        return SystemSpec(kind="centralized", controller=ids[0])
    if kind == "decentralized" and len(ids) >= 4:
        half = len(ids) // 2
        teams = {"alpha": tuple(ids[:half]), "beta": tuple(ids[half:])}
        return SystemSpec(kind="decentralized", teams=teams,
                          leaders={"alpha": ids[0], "beta": ids[half]})
    return SystemSpec(kind="distributed")
