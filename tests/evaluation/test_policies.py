"""Policies: the allocator and the rate model chosen per mission, shipped or plug-in."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from bnmrta.agents.mrta import allocate
from bnmrta.allocation import SOLVERS
from bnmrta.cli.app import app
from bnmrta.core.domain import ALLOCATORS, Mission
from bnmrta.errors import InputError
from bnmrta.evaluation import policies
from bnmrta.evaluation.policies import cost_horizon, score_floor
from bnmrta.io.mission_file import load_mission
from bnmrta.mission.simulate import run_mission
from bnmrta.rates import mission_rates
from tests.mission.conftest import MISSIONS

#: R1 is next to the task with a camera in bad condition; R2 is 25 inches further, camera good.
NEAR_OR_GOOD: dict[str, Any] = {
    "name": "near-or-good", "cpts": "expert", "map": {"bounds": [[-5, -5], [60, 10]]},
    "robots": [
        {"id": "R1", "skills": ["driving", "camera"], "skill_condition": {"camera": 0.05},
         "battery": 3.3, "position": [0, 0]},
        {"id": "R2", "skills": ["driving", "camera"], "battery": 3.3, "position": [30, 0]}],
    "tasks": [{"id": "T1", "skills": ["driving", "camera"], "target": [5, 0]}],
    "world": {"time_limit": 120},
}


def _mission(**update: Any) -> Mission:
    return Mission.model_validate({**NEAR_OR_GOOD, **update})


def test_the_shipped_names_are_the_solvers_and_the_defaults_are_the_thesis() -> None:
    m = load_mission(MISSIONS / "ch9_search_and_rescue.yaml")
    assert (m.allocation, m.rates) == ("exact", "networks")
    for name in ALLOCATORS:
        assert policies.allocator(name) is SOLVERS[name]
    assert set(policies.SHIPPED_RATE_MODELS) == {"networks", "cost", "random"}


def test_networks_pick_the_good_camera_and_the_cost_dispatcher_the_nearest_robot() -> None:
    first = {}
    for rates in ("networks", "cost"):
        result = run_mission(_mission(rates=rates), seed=0)
        assert result.success, result.verdict
        first[rates] = result.processes[0].assignments
    assert first == {"networks": {"T1": ("R2",)}, "cost": {"T1": ("R1",)}}


def test_the_cost_score_is_linear_in_travel_time_above_the_threshold() -> None:
    m = _mission(rates="cost")
    table = mission_rates(m)
    floor, horizon = score_floor(m.threshold), cost_horizon(m)
    assert horizon == pytest.approx(4 * (65 + 15) / 2.0)
    want = floor + (1 - floor) * (1 - table.travel_seconds[:, 0] / horizon)
    assert table.rates[:, 0] == pytest.approx(want, abs=1e-12)
    assert table.travel_seconds[:, 0] == pytest.approx([2.5, 12.5])
    # a robot without the camera, or with it failed, scores 0 whatever its distance
    lacks = m.robots[0].model_copy(update={"skills": ("driving",), "skill_condition": {}})
    broken = m.robots[1].model_copy(update={"failed_skills": ("camera",)})
    assert mission_rates(m, robots=[lacks, broken]).rates[:, 0].tolist() == [0.0, 0.0]


def test_random_scores_are_fixed_per_seed_robot_and_task() -> None:
    a = mission_rates(_mission(rates="random", seed=3)).rates
    b = mission_rates(_mission(rates="random", seed=3)).rates
    c = mission_rates(_mission(rates="random", seed=4)).rates
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.all((a > score_floor(0.05)) & (a < 1.0))


def test_the_thesis_ga_runs_inside_a_mission() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_mission(MISSIONS / "ch8_distributed.yaml").model_copy(
            update={"allocation": "ga"})
        result = run_mission(m, seed=0)
    assert result.success
    assert {p.solver for p in result.processes} == {"ga"}
    # on this small mission the GA finds the exact allocations of Sec. 8.5 every time
    assert result.allocation_sequence() == [
        {"T1": ("R3",), "T3": ("R6",)}, {"T2": ("R1",), "T4": ("R4", "R5")},
        {"T5": ("R1", "R2"), "T6": ("R3",)}]


def test_a_plugin_allocator_and_rate_model_load_by_import_path(tmp_path: Path) -> None:
    doc = {**NEAR_OR_GOOD, "allocation": "tests.evaluation.plugins:solve",
           "rates": "tests.evaluation.plugins:model"}
    path = tmp_path / "plugin.yaml"
    path.write_text(yaml.safe_dump(doc))
    m = load_mission(path)
    result = run_mission(m, seed=0)
    assert result.success
    p = result.processes[0]
    assert p.solver == "fewest-options-first"
    # the bids are the plug-in's: the networks' rate times exp(-D / 150)
    nets = mission_rates(m.model_copy(update={"rates": "networks"}))
    want = nets.rates[:, 0] * np.exp(-nets.travel_seconds[:, 0] / 150.0)
    assert [p.rate(r, "T1") for r in ("R1", "R2")] == pytest.approx(want, abs=1e-12)


def test_a_plugin_that_breaks_rule_one_is_refused() -> None:
    m = _mission(allocation="tests.evaluation.plugins:broken", tasks=[
        {"id": "T1", "skills": ["driving", "camera"], "target": [5, 0]},
        {"id": "T2", "skills": ["driving", "camera"], "target": [25, 0]}])
    with pytest.raises(ValueError, match=r"robot listed|Rule I"):
        allocate(m, list(m.robots), list(m.tasks), np.full((2, 2), 0.5))


@pytest.mark.parametrize(("field", "value", "says"), [
    ("allocation", "fastest", "unknown allocator 'fastest'"),
    ("rates", "bayes", "unknown rate model 'bayes'"),
    ("allocation", "no_such_pkg.alloc:solve", "cannot import 'no_such_pkg.alloc'"),
    ("rates", "tests.evaluation.plugins:nothing", "has no function 'nothing'"),
])
def test_a_bad_name_is_one_line_naming_the_file_and_field(tmp_path: Path, field: str,
                                                          value: str, says: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({**NEAR_OR_GOOD, field: value}))
    with pytest.raises(InputError) as e:
        load_mission(path)
    assert str(e.value).startswith(f"{path}: {field}: ") and says in str(e.value)
    out = CliRunner().invoke(app, ["run", str(path)])
    assert out.exit_code == 2
    lines = [ln for ln in out.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: {field}: ")
