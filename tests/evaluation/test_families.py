"""Mission families and `bnmrta generate`: missions of a kind, a function of seed and
parameters, written as readable mission files that load and run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from bnmrta.agents.mrta import allocate
from bnmrta.cli.app import app
from bnmrta.core.domain import Mission, WorldSpec
from bnmrta.errors import InputError
from bnmrta.evaluation.families import FAMILIES, generate, mission_yaml
from bnmrta.io.mission_file import load_mission, mission_from_document
from bnmrta.mission.simulate import run_mission
from bnmrta.world.grid import mission_grid
from bnmrta.world.travel import travel_seconds


def _same(a: Mission, b: Mission) -> bool:
    return a.model_dump(exclude={"extra"}) == b.model_dump(exclude={"extra"})


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_a_mission_is_a_function_of_family_seed_and_parameters(family: str) -> None:
    assert _same(generate(family, 11), generate(family, 11))
    assert not _same(generate(family, 11), generate(family, 12))
    assert not _same(generate(family, 11), generate(family, 11, {"robots": 7}))


@pytest.mark.parametrize("family", sorted(FAMILIES))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_file_reads_back_as_the_same_mission(family: str, seed: int) -> None:
    m = generate(family, seed)
    text = mission_yaml(m, "a comment")
    assert text.startswith("# a comment\n")
    back = mission_from_document(yaml.safe_load(text), "generated")
    assert _same(m, back)
    # readable: one line per robot and task
    assert sum(ln.startswith("  - {id: R") for ln in text.splitlines()) == len(m.robots)


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_every_task_can_be_reached_from_every_start(family: str) -> None:
    for seed in range(5):
        m = generate(family, seed)
        assert np.all(np.isfinite(travel_seconds(m, mission_grid(m), m.robots, m.tasks)))


def test_search_and_rescue_is_chapter_nine_shaped() -> None:
    m = generate("search_rescue", 4)
    assert len(m.robots) == 6 and len(m.tasks) == 7          # 3 sites, 3 deliveries, gather
    assert [t.id for t in m.tasks] == ["detect1", "deliver1", "detect2", "deliver2",
                                       "detect3", "deliver3", "gather"]
    assert [str(t.robots) for t in m.tasks][-1] == "all:camera"
    assert sum("camera" in r.skills for r in m.robots) == 3
    assert m.map is not None
    assert sum(not b.known for b in m.map.obstacles) == 1
    big = generate("search_rescue", 4, {"robots": 10, "sites": 5, "camera_share": 0.3,
                                        "gather": False, "obstacles": 0})
    assert len(big.robots) == 10 and len(big.tasks) == 10
    assert sum("camera" in r.skills for r in big.robots) == 3
    assert big.map is not None and big.map.obstacles == ()


def test_generated_missions_use_the_uncertain_world_at_the_family_rates() -> None:
    m = generate("search_rescue", 0, {"failure_rate": 0.6, "degradation_rate": 0.9,
                                      "obstacle_rate": 1.2, "p_bad": 0.25})
    w = m.world
    assert w.model == "uncertain" and m.faults == ()
    assert w.fault_rates.robot_failure == pytest.approx(0.01)          # 0.6 per minute
    assert w.fault_rates.skill_degradation == pytest.approx(0.9 / 60 / 3)  # per skill
    assert w.fault_rates.obstacle == pytest.approx(0.02)
    assert dict(w.conditions.p_bad) == {"*": 0.25, "driving": 0.5}
    calm = generate("search_rescue", 0, {"failure_rate": 0, "degradation_rate": 0,
                                         "obstacle_rate": 0})
    assert calm.world.fault_rates.robot_failure == 0.0


def test_the_world_draws_the_random_failures_at_that_rate() -> None:
    """6 robots at 3 failures per robot-minute: over 10 runs of at least 5 s each, the world
    fails every robot that lives long enough (P(survive 5 s) = e^-0.25 = 0.78 per robot); at
    the rate 0 it fails none at random."""
    busy = [run_mission(generate("search_rescue", s, {"failure_rate": 3.0, "time_limit": 60}),
                        until=5.0) for s in range(10)]
    random_failures = sum(1 for r in busy for e in r.events
                          if e["kind"] == "robot_failure" and e.get("reason") == "random")
    n = 6 * 10
    p = 1 - np.exp(-3.0 / 60 * 5.0)
    assert abs(random_failures - n * p) < 4 * np.sqrt(n * p * (1 - p))
    calm = run_mission(generate("search_rescue", 0, {"failure_rate": 0}), until=5.0)
    assert not any(e.get("reason") == "random" for e in calm.events
                   if e["kind"] == "robot_failure")


def test_warehouse_orders_arrive_over_the_window() -> None:
    m = generate("warehouse", 5, {"orders": 8, "at_start": 0.25, "window": 30})
    orders = [t for t in m.tasks if t.id.startswith("order")]
    assert len(orders) == 8 and all(t.deliver_to is not None for t in orders)
    assert sum(t.at_start for t in orders) == 2
    late = [float(t.release[0][2:]) for t in orders if not t.at_start]
    assert all(1.0 <= t <= 30.0 for t in late)


def _nominal(m: Mission) -> Mission:
    """The same mission in the nominal world (no hidden conditions, no random faults)."""
    return m.model_copy(update={"world": WorldSpec(time_limit=m.world.time_limit)})


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_generated_missions_run_to_success_in_the_nominal_world(family: str) -> None:
    """Seeds 1-3 of both families complete every task when nothing goes wrong (the
    warehouse's, before the carry rule below, livelocked: a carried order re-awarded to
    another robot, which found no target at the order's point)."""
    for seed in (1, 2, 3):
        r = run_mission(_nominal(generate(family, seed)))
        assert r.success and r.violations == [], (seed, r.verdict)


def test_a_carried_task_stays_with_its_carrier() -> None:
    """R1 carries T1's target; without the rule the allocator moves R1 to the high-priority
    T2 (its best rate) and gives T1 to R2, who would find nothing at T1's point."""
    m = Mission.model_validate({
        "robots": [{"id": f"R{i}", "skills": ["driving", "arm"], "battery": 3.3,
                    "position": [0, 0]} for i in (1, 2)],
        "tasks": [{"id": "T1", "skills": ["driving", "arm"], "target": [5, 0],
                   "deliver_to": [9, 9], "priority": "low"},
                  {"id": "T2", "skills": ["driving", "arm"], "target": [8, 0],
                   "priority": "high"}]})
    rates = np.array([[0.5, 0.9], [0.6, 0.3]])
    free, _ = allocate(m, list(m.robots), list(m.tasks), rates)
    assert free == {"T1": ["R2"], "T2": ["R1"]}
    kept, _ = allocate(m, list(m.robots), list(m.tasks), rates, {"R1": "T1"})
    assert kept == {"T1": ["R1"], "T2": ["R2"]}


def test_generate_writes_a_mission_that_runs(tmp_path: Path) -> None:
    out = tmp_path / "m.yaml"
    res = CliRunner().invoke(app, ["generate", "warehouse", "--seed", "3", "--param",
                                   "robots=5", "--param", "orders=4", "--out", str(out)])
    assert res.exit_code == 0, res.output
    text = out.read_text()
    assert text.startswith("# Generated by: bnmrta generate warehouse --seed 3 --param "
                           "robots=5 --param orders=4\n")
    m = load_mission(out)
    assert _same(m, generate("warehouse", 3, {"robots": 5, "orders": 4}))
    r = run_mission(m)
    assert r.violations == [] and r.verdict in ("all tasks completed", "stalled",
                                                "time limit reached")
    assert len(r.completed) >= 1 and r.attempts


@pytest.mark.parametrize(("args", "says"), [
    (["nowhere"], "error: FAMILY: unknown family 'nowhere' (known: search_rescue, warehouse)"),
    (["warehouse", "--param", "robots=0"], "error: --param: robots: must be at least 1, not 0"),
    (["warehouse", "--param", "colour=red"], "error: --param: colour: family warehouse has no "
                                             "parameter 'colour'"),
    (["warehouse", "--param", "robots"], "error: --param: give parameters as name=value"),
    (["search_rescue", "--param", "system=ring"], "error: --param: system: must be "
                                                  "distributed or centralized"),
])
def test_bad_input_is_one_line_exit_two_and_nothing_written(tmp_path: Path, args: list[str],
                                                            says: str) -> None:
    out = tmp_path / "m.yaml"
    res = CliRunner().invoke(app, ["generate", *args, "--out", str(out)])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(says), res.output
    assert not out.exists()


def test_unknown_parameter_names_the_field_it_came_from() -> None:
    with pytest.raises(InputError) as e:
        FAMILIES["warehouse"].resolve({"orders": "many"}, "c.yaml", "families[0].params")
    assert str(e.value) == "c.yaml: families[0].params.orders: must be an integer, not 'many'"


def test_reachability_from_components_is_that_of_finite_travel_costs() -> None:
    """`_reachable` tells from the grid's components what every travel cost being finite
    tells (a field per goal): over 240 layouts of both families with random walls added to the
    known map and some robots moved anywhere (in obstacles, beside them, off the map); both
    answers occur."""
    import random

    from bnmrta.core.domain import Box
    from bnmrta.evaluation.families import _reachable

    rng = random.Random(11)
    seen = {True: 0, False: 0}
    for k in range(240):
        m = generate(("search_rescue", "warehouse")[k % 2], k // 2)
        assert m.map is not None
        (x0, y0), (x1, y1) = m.map.bounds
        walls = []
        for _ in range(rng.randrange(0, 6)):
            if rng.random() < 0.5:       # a wall across x at a random x, with or without a gap
                x = rng.uniform(x0, x1)
                walls.append(Box(min=(x, y0 - 1.0), max=(x + rng.uniform(0.5, 3.0),
                                                       rng.uniform(y0, y1 + 1.0))))
            else:
                y = rng.uniform(y0, y1)
                walls.append(Box(min=(rng.uniform(x0 - 1.0, x1), y),
                                 max=(x1 + 1.0, y + rng.uniform(0.5, 3.0))))
        robots = [r.model_copy(update={"position": (rng.uniform(x0 - 2.0, x1 + 2.0),
                                                    rng.uniform(y0 - 2.0, y1 + 2.0))})
                  if rng.random() < 0.2 else r for r in m.robots]
        varied = m.model_copy(update={"robots": robots, "map": m.map.model_copy(
            update={"obstacles": (*m.map.obstacles, *walls)})})
        costs = travel_seconds(varied, mission_grid(varied), varied.robots, varied.tasks)
        expected = bool(np.all(np.isfinite(costs)))
        assert _reachable(varied) is expected, k
        seen[expected] += 1
    assert seen[True] > 40 and seen[False] > 40, seen
