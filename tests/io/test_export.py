"""BIF / XMLBIF exports read back by pyAgrum (and pgmpy) with the same posterior; drawings;
refusal of the unnormalised thesis-as-run tables; the `bnmrta network` command."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pyagrum as gum
import pytest

from bnmrta.core.domain import Task
from bnmrta.core.network import Node, TaskNetwork, build_task_network, posterior_success
from bnmrta.core.tables import expert_tables, thesis_as_run_tables
from bnmrta.io.export import (
    UnnormalisedExportError,
    export_network,
    network_to_bif,
    render,
)
from bnmrta.io.mission_file import load_mission
from bnmrta.rates import mission_rates
from tests.conftest import MISSIONS
from tests.core._reference import random_robot, random_tables, random_task


def _ch8_network(task: str = "T1", robot: str = "R1") -> TaskNetwork:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_mission(MISSIONS / "ch8_centralized.yaml")
    ts = expert_tables()
    rt = mission_rates(m, [m.task(task)], tables=ts)
    i = rt.robots.index(robot)
    return build_task_network(m.task(task), m.robot(robot), ts, m.robots,
                              float(rt.travel_seconds[i, 0]))


def _random_network(seed: int, k: int) -> TaskNetwork:
    rng = np.random.default_rng(seed)
    ts = random_tables(rng, [k], ["T1"])
    robot = random_robot(rng, "R1")
    return build_task_network(random_task(rng, "T1", k), robot, ts, [robot],
                              float(rng.uniform(0, 50)))


def _agrum_posterior(path: Path, net: TaskNetwork) -> float:
    bn = gum.loadBN(str(path))
    ie = gum.LazyPropagation(bn)
    ie.addJointTarget({"C", "H"})
    ie.setEvidence(net.evidence_states())
    ie.makeInference()
    return float(ie.jointPosterior({"C", "H"})[{"C": "Yes", "H": "Yes"}])


def _rounded(net: TaskNetwork, dtype: type[np.floating]) -> TaskNetwork:
    nodes = tuple(Node(n.name, n.label, n.states, n.state_labels, n.parents,
                       n.cpt.astype(dtype).astype(np.float64), n.skill) for n in net.nodes)
    return TaskNetwork(net.task_id, net.robot_id, net.table_set, nodes, net.skills,
                       net.evidence, net.travel_seconds)


@pytest.mark.parametrize(("seed", "k"), [(1, 1), (2, 2), (3, 3), (4, 6)])
def test_xmlbif_reads_back_exactly_in_pyagrum(tmp_path: Path, seed: int, k: int) -> None:
    net = _random_network(seed, k)
    path = tmp_path / "net.bifxml"  # pyAgrum picks the reader by extension
    export_network(net, "xmlbif", path)
    assert _agrum_posterior(path, net) == pytest.approx(posterior_success(net), abs=1e-12)
    bn = gum.loadBN(str(path))
    assert sorted(bn.names()) == sorted(net.names)
    assert {(bn.variable(a).name(), bn.variable(b).name()) for a, b in bn.arcs()} == set(
        net.edges)


@pytest.mark.parametrize(("seed", "k"), [(1, 1), (2, 2), (3, 3), (4, 6)])
def test_bif_reads_back_in_pyagrum(tmp_path: Path, seed: int, k: int) -> None:
    """pyAgrum 3.3.1's BIF reader parses numbers in single precision: the file is exact (see
    pgmpy below), and pyAgrum's posterior is that of the float32-rounded tables to 1e-12."""
    net = _random_network(seed, k)
    path = tmp_path / "net.bif"
    export_network(net, "bif", path)
    bn = gum.loadBN(str(path))
    f = net.node("F")
    got = np.array([bn.cpt("F")[{"D": d, "E": e}] for d in range(f.cpt.shape[0])
                    for e in range(f.cpt.shape[1])]).reshape(f.cpt.shape)
    np.testing.assert_array_equal(got, f.cpt.astype(np.float32).astype(np.float64))
    p32 = posterior_success(_rounded(net, np.float32))
    assert _agrum_posterior(path, net) == pytest.approx(p32, abs=1e-12)
    assert _agrum_posterior(path, net) == pytest.approx(posterior_success(net), rel=1e-5)


def test_ch8_pair_exports_agree(tmp_path: Path) -> None:
    net = _ch8_network()
    assert posterior_success(net) == pytest.approx(0.26873811461, abs=1e-11)
    export_network(net, "xmlbif", tmp_path / "t1.bifxml")
    export_network(net, "bif", tmp_path / "t1.bif")
    assert _agrum_posterior(tmp_path / "t1.bifxml", net) == pytest.approx(0.26873811461,
                                                                         abs=1e-12)
    assert _agrum_posterior(tmp_path / "t1.bif", net) == pytest.approx(0.26873811461,
                                                                      abs=1e-6)


def test_pgmpy_reads_both_exactly(tmp_path: Path) -> None:
    pytest.importorskip("pgmpy")
    from pgmpy.inference import VariableElimination
    from pgmpy.readwrite import BIFReader, XMLBIFReader

    net = _random_network(7, 3)
    export_network(net, "bif", tmp_path / "n.bif")
    export_network(net, "xmlbif", tmp_path / "n.xml")
    for model in (BIFReader(str(tmp_path / "n.bif")).get_model(),
                  XMLBIFReader(str(tmp_path / "n.xml")).get_model()):
        q = VariableElimination(model).query(["C", "H"], evidence=net.evidence_states(),
                                             joint=True, show_progress=False)
        assert float(q.get_value(C="Yes", H="Yes")) == pytest.approx(posterior_success(net),
                                                                     abs=1e-12)


def test_bif_text() -> None:
    text = network_to_bif(_ch8_network())
    assert "network task_T1_robot_R1 {" in text
    assert "variable K {\n  type discrete [ 2 ] { Good, Bad };\n" in text
    assert "  property label = condition of driving ;\n" in text
    assert "probability ( G | C, K, M ) {\n  (Yes, Good, Good) 0.9, 0.09999999999999998;" in text
    assert "probability ( A ) {\n  table 0.25, 0.25, 0.25, 0.25;\n}" in text
    assert "// evidence of the pair: A=n1, B=MT, E=v3_4, D=t18_21s, J=Yes, L=Yes" in text


def test_thesis_as_run_is_refused_for_files_but_drawn(tmp_path: Path) -> None:
    task = Task(id="T1", skills=("driving",), target=(0, 0))
    robot = random_robot(np.random.default_rng(0), "R1")
    net = build_task_network(task, robot, thesis_as_run_tables(), [robot], 5.0)
    for fmt in ("bif", "xmlbif"):
        with pytest.raises(UnnormalisedExportError) as e:
            export_network(net, fmt, tmp_path / f"x.{fmt}")
        msg = str(e.value)
        assert "'thesis-as-run'" in msg and "node H" in msg and "\n" not in msg
        assert "C=Yes, F=Yes, G=No sums to 0.1" in msg
    assert not list(tmp_path.iterdir())
    export_network(net, "svg", tmp_path / "x.svg")
    assert "not normalised" in (tmp_path / "x.svg").read_text()


@pytest.mark.parametrize("cpts", [False, True])
def test_drawings(tmp_path: Path, cpts: bool) -> None:
    net = _ch8_network()
    export_network(net, "svg", tmp_path / "n.svg", cpts=cpts)
    export_network(net, "png", tmp_path / "n.png", cpts=cpts)
    svg = (tmp_path / "n.svg").read_text()
    assert svg.startswith("<?xml") and "<svg" in svg
    for word in ("condition of", "takes the task", "= MT", "= 18-21 s", "0.268738"):
        assert word in svg
    assert ("P(Yes|evidence)=0.7" in svg) == cpts
    assert (tmp_path / "n.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="unknown export format"):
        render(net, "dot")
