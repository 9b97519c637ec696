"""The explicit task network: names, CPT layout, priors from the team, evidence, and the
brute-force oracle against the engine on the thesis-as-run (unnormalised) tables."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from bnmrta.core.domain import Mission, Robot, RobotType, Task
from bnmrta.core.inference import robot_evidence
from bnmrta.core.network import (
    PRIOR_FLOOR,
    build_task_network,
    joint_query,
    posterior_success,
    robot_k_table,
    skill_node_names,
    team_prior,
)
from bnmrta.core.tables import expert_tables, thesis_as_run_tables
from bnmrta.io.mission_file import load_mission
from bnmrta.rates import mission_rates
from tests.conftest import MISSIONS, printed_table
from tests.core._reference import own_k_table


def _mission(name: str) -> Mission:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_mission(MISSIONS / f"{name}.yaml")


def _robot(**kw: object) -> Robot:
    base: dict[str, object] = {"id": "R1", "skills": ("driving", "camera"), "battery": 3.3,
                               "position": (0.0, 0.0)}
    return Robot.model_validate({**base, **kw})


SIX = ("driving", "camera", "arm", "sensor", "gripper", "lidar")


def test_node_names_follow_the_thesis_then_numbered() -> None:
    assert [skill_node_names(i) for i in range(6)] == [
        ("J", "K"), ("L", "M"), ("N", "O"), ("J4", "K4"), ("J5", "K5"), ("J6", "K6")]
    net = build_task_network(Task(id="T1", skills=SIX, target=(0, 0)), _robot(),
                             expert_tables(), [_robot()])
    assert net.names == ("A", "B", "C", "D", "E", "F", "J", "K", "L", "M", "N", "O",
                         "J4", "K4", "J5", "K5", "J6", "K6", "G", "H")
    assert net.node("G").parents == ("C", "K", "M", "O", "K4", "K5", "K6")
    assert net.node("G").cpt.shape == (2,) * 8
    assert net.node("M").label == "condition of camera" and net.node("L").label == "camera"
    assert net.skill_nodes("gripper") == ("J5", "K5")


def test_structure_and_cpt_axes_of_fig_6_2() -> None:
    ts = expert_tables()
    task = Task(id="T1", skills=("driving", "camera"), target=(0, 0))
    net = build_task_network(task, _robot(), ts, [_robot()])
    assert set(net.edges) == {("A", "C"), ("B", "C"), ("C", "D"), ("D", "F"), ("E", "F"),
                              ("J", "K"), ("L", "M"), ("C", "G"), ("K", "G"), ("M", "G"),
                              ("C", "H"), ("F", "H"), ("G", "H")}
    seen: set[str] = set()
    for n in net.nodes:  # topological order
        assert set(n.parents) <= seen
        seen.add(n.name)
        assert n.cpt.shape == (*(net.node(p).card for p in n.parents), n.card)
    assert net.node("C").cpt[3, 1, 0] == 0.3                 # P(C=Yes | A>2, MT), Table 6.3
    assert net.node("F").cpt[0, 2, 0] == 0.999               # P(F=Yes | 0-3 s, 4-5 V), 6.6
    assert net.node("G").cpt[0, 0, 1, 0] == 0.001            # Table 6.14
    assert net.node("H").cpt[0, 0, 0, 0] == 0.9              # Table 6.11
    assert net.node("D").state_labels[0] == "0-3 s" and net.node("D").states[-1] == "t42plus"
    assert net.node("E").states == ("v2_3", "v3_4", "v4_5")
    np.testing.assert_allclose(net.node("A").cpt, [0.25] * 4)       # Table 6.1
    np.testing.assert_allclose(net.node("E").cpt, [1 / 3] * 3)      # Table 6.5
    assert net.normalised


@pytest.mark.parametrize(("mission", "p_st"), [("ch8_centralized", 5 / 6),
                                                ("ch8_decentralized", 4 / 6),
                                                ("ch8_distributed", 0.999)])
def test_priors_from_team_composition(mission: str, p_st: float) -> None:
    """Tables 8.3 (0.833333) and 8.4 (0.666667); all ST 0.999 as Table 6.2; driving 0.999 as
    Table 6.7; camera on 3 of 6 robots 0.5 as Table 6.12; a skill nobody has 0.001."""
    m = _mission(mission)
    task = Task(id="TX", skills=("driving", "camera", "sensor"), target=(0, 0))
    net = build_task_network(task, m.robots[0], expert_tables(), m.robots)
    assert net.node("B").cpt[0] == pytest.approx(p_st, abs=1e-15)
    assert net.node("J").cpt[0] == 0.999
    assert net.node("L").cpt[0] == 0.5
    assert net.node("N").cpt[0] == PRIOR_FLOOR
    assert round(float(net.node("B").cpt[0]), 6) == {5 / 6: 0.833333, 4 / 6: 0.666667,
                                                     0.999: 0.999}[p_st]


def test_team_prior_rule() -> None:
    assert team_prior(6, 6) == 0.999 and team_prior(0, 6) == 0.001
    assert team_prior(1, 2) == 0.5 and team_prior(1, 1000) == 0.001
    assert team_prior(999, 1000) == 0.999 and team_prior(2, 1000) == 0.002
    with pytest.raises(ValueError):
        team_prior(0, 0)


@pytest.mark.parametrize("kw", [
    {},
    {"skill_condition": {"driving": 0.42}},
    {"failed": True},
    {"failed_skills": ("camera",)},
    {"skills": ("camera",)},
    {"skills": ("camera",), "failed": True},
])
def test_robot_k_tables_are_the_engines_rows(kw: dict[str, object]) -> None:
    ts = expert_tables()
    r = _robot(**kw)
    ev = robot_evidence([r], ts, ["driving", "camera", "arm"])
    for j, s in enumerate(ev.skills):
        k = robot_k_table(r, s, ts)
        np.testing.assert_array_equal(k, own_k_table(r, s, ts))
        assert k[0 if s in r.skills else 1, 0] == ev.p_good[0, j]


def test_k_table_values() -> None:
    ts = expert_tables()
    np.testing.assert_allclose(robot_k_table(_robot(), "driving", ts), [[0.8, 0.2],
                                                                        [0.001, 0.999]])
    np.testing.assert_allclose(robot_k_table(_robot(failed=True), "driving", ts),
                               [[0.001, 0.999], [0.001, 0.999]])        # Table 6.9
    np.testing.assert_allclose(robot_k_table(_robot(skill_condition={"camera": 0.3}),
                                             "camera", ts), [[0.3, 0.7], [0.001, 0.999]])


def test_pair_evidence() -> None:
    m = _mission("ch8_centralized")
    rt = mission_rates(m, [m.task("T1")], tables=expert_tables())
    net = build_task_network(m.task("T1"), m.robot("R1"), expert_tables(), m.robots,
                             float(rt.travel_seconds[0, 0]))
    # R1: MT, one other task (coordination), 3.3 V; T1 at (20, 20) from (0, -10): octile
    # 30 + 20 (sqrt 2 - 1) = 38.28 in at 2 in/s = 19.14 s, bin 18-21 s.
    assert rt.travel_seconds[0, 0] == pytest.approx(19.1421356, abs=1e-6)
    assert dict(net.evidence) == {"A": 1, "B": 1, "E": 1, "D": 6, "J": 0, "L": 0}
    assert net.evidence_states() == {"A": "n1", "B": "MT", "E": "v3_4", "D": "t18_21s",
                                     "J": "Yes", "L": "Yes"}
    lacking = build_task_network(m.task("T3"), m.robot("R1"), expert_tables(), m.robots)
    assert lacking.evidence["L"] == 1 and "D" not in lacking.evidence


def test_unreachable_and_nan_costs() -> None:
    task = Task(id="T1", skills=("driving",), target=(0, 0))
    net = build_task_network(task, _robot(), expert_tables(), [_robot()], float("inf"))
    assert "D" not in net.evidence
    with pytest.raises(ValueError, match="NaN"):
        build_task_network(task, _robot(), expert_tables(), [_robot()], float("nan"))


def test_joint_query_basics() -> None:
    ts = expert_tables()
    task = Task(id="T1", skills=("driving", "camera"), target=(0, 0))
    net = build_task_network(task, _robot(), ts, [_robot()], 4.0)
    ev = net.evidence
    p = {h: joint_query(net, ev, {"H": h}) for h in (0, 1)}
    assert p[0] + p[1] == pytest.approx(1.0, abs=1e-15)
    both = sum(joint_query(net, ev, {"C": c, "H": h}) for c in (0, 1) for h in (0, 1))
    assert both == pytest.approx(1.0, abs=1e-15)
    by_name = joint_query(net, net.evidence_states(), {"C": "Yes", "H": "Yes"})
    assert by_name == posterior_success(net)
    assert joint_query(net, ev, {"A": 1}) == 0.0 and joint_query(net, ev, {"A": 0}) == 1.0
    # The closed form of docs/reproducing.md §2.1 with a normalised H (Den = 1): ST, A=0,
    # driving 0.8 and camera 0.9 good, cost bin 3-6 s at 3-4 V.
    pc, f, g = 0.9, 0.9, 0.9 * 0.8 * 0.9 + 0.001 * (0.8 * 0.1 + 0.2 * 0.9) + 1e-4 * 0.2 * 0.1
    expected = pc * (0.9 * f * g + 0.01 * f * (1 - g) + 0.01 * (1 - f) * g
                     + 0.001 * (1 - f) * (1 - g))
    assert posterior_success(net) == pytest.approx(expected, abs=1e-15)
    with pytest.raises(KeyError):
        joint_query(net, ev, {"Z": 0})
    with pytest.raises(ValueError, match="unknown state"):
        joint_query(net, ev, {"H": "Maybe"})
    with pytest.raises(ValueError, match="outside"):
        joint_query(net, {"A": 4}, {"H": 0})


# --------------------------------------------------------------------------- Chapter 8
START = [("8_5", "ch8_centralized"), ("8_8", "ch8_decentralized"),
         ("8_11", "ch8_distributed")]


@pytest.mark.parametrize("mission", ["ch8_centralized", "ch8_decentralized",
                                     "ch8_distributed"])
@pytest.mark.parametrize("failed", [(), ("R6",), ("R2", "R4")])
def test_oracle_equals_engine_on_thesis_as_run_tables(mission: str,
                                                      failed: tuple[str, ...]) -> None:
    """Every robot x task of Chapter 8 (all six tasks, failures as in Sec. 8.6), with the
    unnormalised H table: the ratio of the two brute-force sums is the engine's value."""
    m = _mission(mission)
    robots = tuple(r.model_copy(update={"failed": r.id in failed}) for r in m.robots)
    m = m.model_copy(update={"robots": robots})
    ts = thesis_as_run_tables()
    rt = mission_rates(m, m.tasks, tables=ts)
    for i, r in enumerate(m.robots):
        for j, t in enumerate(m.tasks):
            net = build_task_network(t, r, ts, m.robots, float(rt.travel_seconds[i, j]))
            assert not net.normalised
            assert abs(posterior_success(net) - rt.rates[i, j]) <= 1e-12, (r.id, t.id)


@pytest.mark.parametrize(("table", "mission"), START)
def test_oracle_reproduces_printed_chapter8_tables(table: str, mission: str) -> None:
    tasks, printed = printed_table(table)
    m = _mission(mission)
    ts = thesis_as_run_tables()
    rt = mission_rates(m, [m.task(t) for t in tasks], tables=ts)
    for i, r in enumerate(m.robots):
        got = [round(posterior_success(build_task_network(
            m.task(t), r, ts, m.robots, float(rt.travel_seconds[i, j]))), 6)
            for j, t in enumerate(tasks)]
        assert got == printed[r.id], (table, r.id)


def test_priors_cancel_out_of_the_success_rate() -> None:
    """P(A), P(B), P(E), P(J) change nothing; the team only sets priors (reproducing.md §2.7)."""
    m = _mission("ch8_centralized")
    ts = thesis_as_run_tables()
    task, robot = m.task("T1"), m.robot("R2")
    alone = build_task_network(task, robot, ts, [robot], 12.0)
    team = build_task_network(task, robot, ts, m.robots, 12.0)
    assert alone.node("B").cpt[0] == 0.999 and team.node("B").cpt[0] == pytest.approx(5 / 6)
    assert posterior_success(alone) == pytest.approx(posterior_success(team), abs=1e-15)
    mt = robot.model_copy(update={"type": RobotType.MT})
    assert build_task_network(task, mt, ts, [mt], 12.0).evidence["B"] == 1
