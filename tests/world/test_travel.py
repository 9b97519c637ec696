"""Cost D, one definition: what `bnmrta rates` prints is what a robot's success-rate agent bids.

The property test draws random maps (bounds, resolution, obstacles), random robots anywhere on
them (on or off the lattice, at their start with `costs:` or moved away, some inside an
obstacle) and random tasks (some delivering, some with a target inside an obstacle), then
compares `mission_rates` for the team in that state with the bid the real `SuccessRateAgent`
of each robot sends from its own knowledge base: equal to the last bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bnmrta.agents.decision import SuccessRateAgent
from bnmrta.agents.framework import RobotContext
from bnmrta.agents.settings import Settings
from bnmrta.agents.setups import seed_kb
from bnmrta.core.domain import Box, MapSpec, Mission, Robot, Task
from bnmrta.core.tables import expert_tables
from bnmrta.kb import KnowledgeBase
from bnmrta.rates import mission_rates
from bnmrta.runtime.base import Message, Performative
from bnmrta.runtime.sim import SimRuntime
from bnmrta.world.grid import Grid, PlanningError, mission_grid, path_still_open
from bnmrta.world.travel import (
    GridCache,
    best_corner,
    corners,
    cost_below,
    delivery_leg,
    one_corners,
    path_lengths,
    same_cost,
    start_costs,
    travel_seconds,
)

SKILLS = ("driving", "camera", "arm", "sensor")


@st.composite
def scenes(draw: st.DrawFn) -> tuple[Mission, list[Robot]]:
    """A mission on a random map and the team in a random later state."""
    res = draw(st.sampled_from([1.0, 0.5, 2.0]))
    w, h = draw(st.integers(8, 30)) * res, draw(st.integers(8, 30)) * res
    x0, y0 = draw(st.integers(-10, 10)) * res, draw(st.integers(-10, 10)) * res

    def point() -> tuple[float, float]:
        return (draw(st.floats(x0, x0 + w, allow_nan=False)),
                draw(st.floats(y0, y0 + h, allow_nan=False)))
    boxes = []
    for _ in range(draw(st.integers(0, 4))):
        (ax, ay), bw, bh = point(), draw(st.floats(0.5, w / 3)), draw(st.floats(0.5, h / 3))
        boxes.append(Box(min=(ax, ay), max=(ax + bw, ay + bh)))
    spec = MapSpec(bounds=((x0, y0), (x0 + w, y0 + h)), resolution=res, obstacles=tuple(boxes))
    n_r, n_t = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    robots = [Robot(id=f"R{i + 1}", skills=draw(st.sets(st.sampled_from(SKILLS), min_size=1)),
                    battery=draw(st.floats(2.1, 4.9)), position=point(),
                    speed=draw(st.floats(0.5, 4.0)))
              for i in range(n_r)]
    tasks = [Task(id=f"T{j + 1}", skills=draw(st.sets(st.sampled_from(SKILLS), min_size=1)),
                  target=point(), work_time=draw(st.floats(0.0, 10.0)),
                  deliver_to=point() if draw(st.booleans()) else None)
             for j in range(n_t)]
    costs = {r.id: {t.id: draw(st.floats(0.0, 50.0)) for t in tasks if draw(st.booleans())}
             for r in robots if draw(st.booleans())}
    mission = Mission(robots=robots, tasks=tasks, map=spec, costs=costs)
    state = []
    for r in robots:
        moved = draw(st.sampled_from(["stays", "nudged", "elsewhere"]))
        pos = r.position if moved == "stays" else (
            (r.position[0] + draw(st.floats(-0.5, 0.5)), r.position[1]) if moved == "nudged"
            else point())
        state.append(r.model_copy(update={"position": pos,
                                          "battery": draw(st.floats(2.1, 4.9))}))
    return mission, state


def agent_bid(mission: Mission, robot: Robot, grids: GridCache) -> list[float]:
    """The bid robot `robot.id`'s success-rate agent sends, from a KB that knows this state."""
    rt = SimRuntime()
    kb = KnowledgeBase(robot_id=robot.id, durable=False)
    try:
        seed_kb(kb, mission, robot.id)
        kb.update_robot(robot.id, position=robot.position, battery=robot.battery)
        cfg = Settings.from_mission(mission, expert_tables())
        ctx = RobotContext(robot.id, rt, kb, cfg, None, shared={"grids": grids})
        agent = SuccessRateAgent(ctx)
        agent.start()
        sent: list[dict[str, Any]] = []
        rt.subscribe(f"{robot.id}/exchange", "local/send", lambda m: sent.append(m.content))
        cfp = {"process": "1:R1", "round": 1, "auctioneer": "R1",
               "tasks": [t.id for t in mission.tasks]}
        rt.publish(Message(Performative.INFORM, f"{robot.id}/drive", "local/bid/compute",
                           {"cfp": cfp, "reply_to": "R1/task_allocation"},
                           receiver=f"{robot.id}/success_rate"))
        rt.run(until=0.01)
        (bid,) = sent[0]["content"]["bids"]
        return [float(x) for x in bid["rates"]]
    finally:
        kb.close()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_rates_equal_what_each_robot_bids(scene: tuple[Mission, list[Robot]]) -> None:
    """60 random scenes; equality is exact, so any second definition of D would show."""
    mission, state = scene
    table = mission_rates(mission, mission.tasks, tables=expert_tables(), robots=state)
    grids = GridCache(mission)          # shared like a simulated team's
    for i, robot in enumerate(state):
        assert agent_bid(mission, robot, grids) == table.rates[i].tolist()
        assert agent_bid(mission, robot, grids) == table.rates[i].tolist()   # fields kept


def test_off_lattice_costs_take_the_best_corner_plus_the_straight_step() -> None:
    grid = Grid(MapSpec(bounds=((0.0, 0.0), (10.0, 10.0))))
    # (2.25, 3.5): corners (2,3), (2,4), (3,3), (3,4); to (2,3) the field is 0
    lengths = path_lengths(grid, [(2.25, 3.5), (2.0, 3.0)], [(2.0, 3.0), (9.0, 3.0)])
    assert lengths[0, 0] == pytest.approx(math.hypot(0.25, 0.5))
    assert lengths[0, 1] == pytest.approx(6.0 + math.hypot(0.75, 0.5))
    assert lengths[1].tolist() == [0.0, 7.0]
    ii, jj, step = corners(grid, [(2.0, 3.0)])
    assert set(zip(ii[0].tolist(), jj[0].tolist(), strict=True)) == {(2, 3)}
    assert step[0].tolist() == [0.0] * 4


def test_blocked_corners_and_unreachable_goals() -> None:
    spec = MapSpec(bounds=((0.0, 0.0), (10.0, 10.0)),
                   obstacles=(Box(min=(2.5, 2.5), max=(3.5, 3.5)),
                              Box(min=(6.5, -1.0), max=(7.5, 11.0))))
    grid = Grid(spec)
    # the corner (3, 3) is blocked: the robot at (2.9, 2.9) goes via another corner
    d = path_lengths(grid, [(2.9, 2.9)], [(0.0, 0.0)])[0, 0]
    assert d == pytest.approx(min(2 * math.sqrt(2) + math.hypot(0.9, 0.9),
                                  3 + math.sqrt(2) + math.hypot(0.1, 0.9)))
    # a goal inside an obstacle, and one behind a wall: infinite
    assert path_lengths(grid, [(0.0, 0.0)], [(3.0, 3.0), (9.0, 5.0)]).tolist() == \
        [[math.inf, math.inf]]


def test_start_costs_hold_only_at_the_start() -> None:
    r = Robot(id="R1", skills=["driving"], battery=3.5, position=(0.0, 0.0))
    t = Task(id="T1", skills=["driving"], target=(4.0, 0.0), work_time=1.0)
    m = Mission(robots=[r], tasks=[t], costs={"R1": {"T1": 30.0}})
    grid = mission_grid(m)
    assert start_costs(m, r) == {"T1": 30.0}
    assert travel_seconds(m, grid, [r], [t]).tolist() == [[30.0]]
    moved = r.model_copy(update={"position": (1.0, 0.0)})
    assert start_costs(m, moved) == {}
    assert travel_seconds(m, grid, [moved], [t]).tolist() == [[3.0 / 2.0 + 1.0]]


def test_the_delivery_leg_is_added() -> None:
    r = Robot(id="R1", skills=["driving", "arm"], battery=3.5, position=(0.0, 0.0))
    t = Task(id="T1", skills=["arm"], target=(4.0, 0.0), deliver_to=(4.0, 3.0))
    m = Mission(robots=[r], tasks=[t])
    assert travel_seconds(m, mission_grid(m), [r], [t]).tolist() == [[(4.0 + 3.0) / 2.0]]
    np.testing.assert_array_equal(travel_seconds(m, mission_grid(m), [], [t]), np.zeros((0, 1)))


def _plain_same_cost(old: Grid, new: Grid, position: tuple[float, float], task: Task) -> bool:
    """`same_cost` with the best corner picked from `corners`' arrays (its argmin)."""
    if bool((old.blocked & ~new.blocked).any()):
        return False
    goal = (float(task.target[0]), float(task.target[1]))
    try:
        f = old.distance_field(goal)
    except PlanningError:
        return False
    ii, jj, step = corners(old, [position])
    k = int(np.argmin(f[ii[0], jj[0]] + step[0]))
    if not math.isfinite(float(f[ii[0, k], jj[0, k]] + step[0, k])):
        return False
    target = old.cell(goal)
    if not path_still_open(old, new, f, (int(ii[0, k]), int(jj[0, k])), target):
        return False
    if task.deliver_to is None:
        return True
    try:
        leg = old.distance_field(task.deliver_to)
    except PlanningError:
        return False
    return path_still_open(old, new, leg, target, old.cell(task.deliver_to))


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenes(), st.data())
def test_same_cost_only_when_the_cost_is_the_same(scene: tuple[Mission, list[Robot]],
                                                  data: st.DataObject) -> None:
    # A new obstacle leaves the cost of a robot's task as it was whenever `same_cost` says
    # so, to the last bit (what the re-allocation agent relies on to skip the new grid's
    # distance fields); each obstacle drawn between the robot and its target, so that it
    # often cuts the route and often does not.
    mission, state = scene
    assert mission.map is not None
    old = mission_grid(mission)
    for robot, task in zip(state, mission.tasks, strict=False):
        new = Grid(mission.map)
        cx = data.draw(st.floats(min(robot.position[0], task.target[0]),
                                 max(robot.position[0], task.target[0])))
        cy = data.draw(st.floats(min(robot.position[1], task.target[1]),
                                 max(robot.position[1], task.target[1])))
        half = data.draw(st.floats(0.2, 3.0))
        new.add_obstacles([Box(min=(cx - half, cy - half), max=(cx + half, cy + half))])
        before = travel_seconds(mission.model_copy(update={"costs": {}}), old, [robot], [task])
        after = travel_seconds(mission.model_copy(update={"costs": {}}), new, [robot], [task])
        same = same_cost(old, new, robot.position, task)
        assert same is _plain_same_cost(old, new, robot.position, task)
        if math.isfinite(float(before[0, 0])) and same:
            assert after.tobytes() == before.tobytes()


def test_same_cost_sees_a_route_cut_and_one_left_open() -> None:
    m = Mission(robots=[Robot(id="R1", skills=["driving"], battery=3.5, position=(0.0, 0.0))],
                tasks=[Task(id="T1", skills=["driving"], target=(10.0, 0.0),
                            deliver_to=(10.0, 8.0))],
                map=MapSpec(bounds=((-2.0, -6.0), (14.0, 12.0))))
    r, t = m.robots[0], m.tasks[0]
    old = mission_grid(m)
    aside, across, on_leg = Grid(m.map), Grid(m.map), Grid(m.map)
    aside.add_obstacles([Box(min=(3.0, -5.0), max=(5.0, -3.0))])    # off the straight route
    across.add_obstacles([Box(min=(4.5, -1.0), max=(5.5, 1.0))])    # across it
    on_leg.add_obstacles([Box(min=(9.0, 3.5), max=(11.0, 4.5))])    # across the delivery leg
    assert same_cost(old, aside, r.position, t)
    assert not same_cost(old, across, r.position, t)
    assert not same_cost(old, on_leg, r.position, t)
    cost = travel_seconds(m, old, [r], [t])
    assert travel_seconds(m, aside, [r], [t]).tobytes() == cost.tobytes()
    assert travel_seconds(m, across, [r], [t])[0, 0] > cost[0, 0]
    assert not same_cost(aside, old, r.position, t)   # not a grid with more points blocked


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_a_live_robots_bounded_searches_give_the_same_costs(
        scene: tuple[Mission, list[Robot]]) -> None:
    """80 random scenes (walls, detours, goals cut off, delivery legs): a live robot's cache
    (`one_robot`, fields searched only as far as the robot) prices every task to the last bit
    as whole fields do, on its first bid and on later ones from elsewhere (a bounded field
    kept, a longer one searched, the whole field)."""
    mission, state = scene
    grid = mission_grid(mission)
    for robot, later in zip(mission.robots, state, strict=True):
        mine = GridCache(mission, one_robot=True)
        for where in (robot, later, robot):
            want = travel_seconds(mission, mission_grid(mission), [where], mission.tasks)
            got = travel_seconds(mission, mine.grid_of([]), [where], mission.tasks, cache=mine)
            assert got.tolist() == want.tolist()
    assert not grid._near                 # the plain path never searches bounded


def test_a_detour_past_the_bound_gets_the_whole_field() -> None:
    # A wall between robot and target: the octile distance is 20, the path round the wall's
    # end (y = 31) about 72, past 1.25 * 20 + 3; the bounded search misses it and the whole field
    # gives the cost, which the grid then keeps.
    spec = MapSpec(bounds=((-40.0, -40.0), (40.0, 40.0)),
                   obstacles=(Box(min=(-1.0, -30.0), max=(1.0, 30.0)),))
    robot = Robot(id="R1", skills=["driving"], battery=3.5, position=(-10.0, 0.0))
    task = Task(id="T1", skills=["driving"], target=(10.0, 0.0))
    mission = Mission(robots=[robot], tasks=[task], map=spec)
    mine = GridCache(mission, one_robot=True)
    grid = mine.grid_of([])
    got = path_lengths(grid, [robot.position], [task.target], near=True)
    want = path_lengths(mission_grid(mission), [robot.position], [task.target])
    assert got.tolist() == want.tolist()
    assert 70.0 < float(got[0, 0]) < 75.0          # round the wall's end
    assert grid.cell(task.target) in grid._near and grid.cell(task.target) in grid._cache
    # near the target the bounded search suffices and the grid searches no whole field
    grid2 = GridCache(mission, one_robot=True).grid_of([])
    near = path_lengths(grid2, [(13.0, 2.0)], [task.target], near=True)
    assert near.tolist() == path_lengths(mission_grid(mission), [(13.0, 2.0)],
                                         [task.target]).tolist()
    assert grid2.cell(task.target) not in grid2._cache


def test_a_bounded_delivery_leg_is_the_whole_fields() -> None:
    spec = MapSpec(bounds=((-40.0, -40.0), (40.0, 40.0)),
                   obstacles=(Box(min=(-1.0, -30.0), max=(1.0, 30.0)),))
    robot = Robot(id="R1", skills=["driving"], battery=3.5, position=(-10.0, 0.0))
    tasks = [Task(id="T1", skills=["driving"], target=(10.0, 0.0), deliver_to=(-10.0, 5.0)),
             Task(id="T2", skills=["driving"], target=(10.0, 0.0), deliver_to=(14.0, 7.5)),
             Task(id="T3", skills=["driving"], target=(10.0, 0.0), deliver_to=(0.0, 0.0))]
    mission = Mission(robots=[robot], tasks=tasks[:2], map=spec)
    mine = GridCache(mission, one_robot=True)
    grid = mine.grid_of([])
    plain = mission_grid(mission)
    legs = [mine.leg(grid, t) for t in tasks]
    assert legs[:2] == [delivery_leg(plain, t) for t in tasks[:2]]
    assert 65.0 < legs[0] < 70.0                    # round the wall: the whole field
    assert grid.cell((-10.0, 5.0)) in grid._cache
    assert grid.cell((14.0, 7.5)) in grid._near and grid.cell((14.0, 7.5)) not in grid._cache
    assert legs[2] == math.inf                      # the delivery point is inside the wall


def _random_grid(rng: np.random.Generator) -> Grid:
    res = float(rng.choice([0.5, 1.0, 2.0, 0.3]))
    x0, y0 = float(rng.integers(-10, 10)) * res, float(rng.integers(-10, 10)) * res
    w, h = float(rng.uniform(4, 30)), float(rng.uniform(4, 30))
    boxes = []
    for _ in range(int(rng.integers(0, 5))):
        ax, ay = float(rng.uniform(x0, x0 + w)), float(rng.uniform(y0, y0 + h))
        boxes.append(Box(min=(ax, ay), max=(ax + float(rng.uniform(0.3, w / 3)),
                                            ay + float(rng.uniform(0.3, h / 3)))))
    return Grid(MapSpec(bounds=((x0, y0), (x0 + w, y0 + h)), resolution=res,
                        obstacles=tuple(boxes)))


def _random_position(rng: np.random.Generator, grid: Grid) -> tuple[float, float]:
    """Anywhere on the map, on a lattice point or line, at or past the bounds."""
    (x0, y0), (x1, y1) = grid.spec.bounds
    res = grid.spec.resolution
    kind = rng.integers(0, 4)
    x, y = float(rng.uniform(x0 - 1, x1 + 1)), float(rng.uniform(y0 - 1, y1 + 1))
    if kind == 1:
        x = x0 + float(rng.integers(0, grid.nx)) * res
    elif kind == 2:
        x = x0 + float(rng.integers(0, grid.nx)) * res
        y = y0 + float(rng.integers(0, grid.ny)) * res
    elif kind == 3:
        off = float(rng.choice([1e-10, -1e-10, 1e-7]))
        x = x0 + float(rng.integers(0, grid.nx)) * res + off
    return (x, y)


def test_one_corners_are_the_open_corners_of_corners_to_the_last_bit() -> None:
    """20,000 random positions on 200 random maps (lattice points and lines, just off them,
    outside the bounds, in obstacles): `one_corners` gives exactly `corners`' open corners."""
    rng = np.random.default_rng(21)
    for _ in range(200):
        grid = _random_grid(rng)
        for _ in range(100):
            p = _random_position(rng, grid)
            ii, jj, step = corners(grid, [p])
            want = {(int(i), int(j), float(s).hex()) for i, j, s in
                    zip(ii[0].tolist(), jj[0].tolist(), step[0].tolist(), strict=True)
                    if math.isfinite(s)}
            got = [(i, j, s.hex()) for i, j, s in one_corners(grid, p)]
            assert len(got) == len(set(got)) and set(got) == want


def test_the_best_corner_is_the_argmin_of_the_corners_sums() -> None:
    """Random maps and goals, positions anywhere and at cell centres (where corners tie in
    open space): the best corner is the one `corners`' argmin picks, the first of a tie."""
    rng = np.random.default_rng(23)
    ties = 0
    for _ in range(150):
        grid = _random_grid(rng)
        (x0, y0), (x1, y1) = grid.spec.bounds
        try:
            f = grid.distance_field((float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))))
        except PlanningError:       # a goal in an obstacle
            continue
        res = grid.spec.resolution
        for k in range(60):
            p = _random_position(rng, grid) if k % 2 else (
                x0 + (float(rng.integers(0, grid.nx - 1)) + 0.5) * res,
                y0 + (float(rng.integers(0, grid.ny - 1)) + 0.5) * res)
            ii, jj, step = corners(grid, [p])
            sums = f[ii[0], jj[0]] + step[0]
            k_min = int(np.argmin(sums))
            want = (int(ii[0, k_min]), int(jj[0, k_min])) if math.isfinite(sums[k_min]) \
                else None
            assert best_corner(grid, f, p) == want
            distinct = len(set(zip(ii[0].tolist(), jj[0].tolist(), strict=True))) == 4
            ties += distinct and int(np.sum(sums == sums[k_min])) > 1
    assert ties > 100


def test_corners_kept_on_a_grid_are_dropped_when_a_point_is_blocked() -> None:
    """Positions asked twice, and again after an obstacle blocked points around some of them:
    the corners kept on the grid are what `corners` gives at that moment, every time."""
    rng = np.random.default_rng(22)
    dropped = 0
    for _ in range(100):
        grid = _random_grid(rng)
        ps = [_random_position(rng, grid) for _ in range(20)]
        for p in ps + ps:
            one_corners(grid, p)
        for p in ps[:3]:        # boxes over three of them, a cell or two wide
            w = float(rng.uniform(0.2, 2.5)) * grid.spec.resolution
            grid.add_obstacles([Box(min=(p[0] - w, p[1] - w), max=(p[0] + w, p[1] + w))])
        for p in ps:
            ii, jj, step = corners(grid, [p])
            want = {(int(i), int(j), float(s).hex()) for i, j, s in
                    zip(ii[0].tolist(), jj[0].tolist(), step[0].tolist(), strict=True)
                    if math.isfinite(s)}
            got = {(i, j, s.hex()) for i, j, s in one_corners(grid, p)}
            assert got == want
            dropped += len(want) < 4
    assert dropped > 100


def _random_mission(rng: np.random.Generator) -> tuple[Grid, Mission, list[Robot]]:
    """A random map, 2-5 robots (the first with a start cost) and 1-6 tasks (some delivering,
    targets anywhere), and the robots' state: half of them moved from their start."""
    grid = _random_grid(rng)

    (x0, y0), (x1, y1) = grid.spec.bounds

    def point(x0: float = x0, y0: float = y0, x1: float = x1,
              y1: float = y1) -> tuple[float, float]:
        return (float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)))
    robots = [Robot(id=f"R{i}", skills=("driving",), battery=3.3, position=point(),
                    speed=float(rng.uniform(0.5, 4.0)))
              for i in range(int(rng.integers(2, 6)))]
    tasks = [Task(id=f"T{j}", skills=("driving",), target=point(),
                  work_time=float(rng.uniform(0, 10)),
                  deliver_to=point() if rng.random() < 0.4 else None)
             for j in range(int(rng.integers(1, 7)))]
    costs = {robots[0].id: {tasks[0].id: float(rng.uniform(0, 50))}}
    mission = Mission(robots=robots, tasks=tasks, map=grid.spec, costs=costs)
    state = [r if rng.random() < 0.5 else r.model_copy(update={"position": point()})
             for r in robots]
    return grid, mission, state


def test_one_robots_costs_are_its_row_of_the_teams_to_the_last_bit() -> None:
    """300 random missions (maps, 2-5 robots anywhere, some at their start with `costs:`,
    tasks delivering or not, targets in obstacles): `travel_seconds` of each robot alone (the
    plain-float path) equals its row of the team's (the array path), without and with a
    shared cache (twice: the second reads the fields and legs the first kept)."""
    rng = np.random.default_rng(22)
    for _ in range(300):
        grid, mission, state = _random_mission(rng)
        tasks = mission.tasks
        team = travel_seconds(mission, grid, state, tasks)
        cache = GridCache(mission)
        g = cache.grid_of([])
        for i, r in enumerate(state):
            assert (travel_seconds(mission, grid, [r], tasks)[0].tolist()
                    == team[i].tolist())
            for _ in range(2):
                assert (travel_seconds(mission, g, [r], tasks, cache=cache)[0].tolist()
                        == team[i].tolist())


def test_a_live_robots_plain_costs_are_its_row_of_the_teams_bounded_ones() -> None:
    """300 random missions: one live robot's costs (`one_robot` cache, the plain-float path,
    bounded searches) equal its row of the team's on such a cache (the array path,
    `path_lengths(near=True)`), to the last bit, on a fresh cache and on one that keeps the
    bounded and whole fields of earlier bids."""
    rng = np.random.default_rng(23)
    for _ in range(300):
        _, mission, state = _random_mission(rng)
        team_cache = GridCache(mission, one_robot=True)
        team = travel_seconds(mission, team_cache.grid_of([]), state, mission.tasks,
                              cache=team_cache)
        kept = GridCache(mission, one_robot=True)
        for i, r in enumerate(state):
            fresh = GridCache(mission, one_robot=True)
            for cache in (fresh, kept, kept):
                got = travel_seconds(mission, cache.grid_of([]), [r], mission.tasks, cache=cache)
                assert got[0].tolist() == team[i].tolist()


def test_cost_below_is_the_cost_or_says_it_is_at_least_the_bound() -> None:
    """300 random missions, every robot and task, bounds around the true cost (below it, at
    it, just above, far above, infinite): `cost_below` gives the exact cost of
    `travel_seconds` or None, and None only when that cost is the bound or more."""
    rng = np.random.default_rng(24)
    nones = exact = 0
    for _ in range(300):
        grid, mission, state = _random_mission(rng)
        want = travel_seconds(mission, grid, state, mission.tasks)
        for i, r in enumerate(state):
            for k, task in enumerate(mission.tasks):
                d = float(want[i, k])
                finite = d if math.isfinite(d) else 10.0
                for bound in (0.0, finite * 0.5, finite, math.nextafter(finite, math.inf),
                              finite * 1.5 + 1.0, math.inf):
                    got = cost_below(mission, Grid(grid.spec), r, task, bound)
                    if got is None:
                        nones += 1
                        assert d >= bound
                    else:
                        exact += 1
                        assert got == d or (math.isinf(got) and math.isinf(d))
    assert nones > 500 and exact > 500
