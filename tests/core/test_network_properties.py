"""The fast engine and the brute-force oracle against pyAgrum's exact inference.

Random normalised table sets (D not uniform, per-task F and H), random robots (missing,
failed, degraded skills; failed robots; ST/MT; 0-5 other tasks; batteries outside 2-5 V),
random tasks with one to six skills, random costs: `success_rate_matrix` over the whole team and
`posterior_success` on the explicit network both equal pyAgrum's P(C=Yes, H=Yes | evidence).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from bnmrta.core.inference import success_rate_matrix
from bnmrta.core.network import build_task_network, joint_query, posterior_success
from tests.core._reference import (
    agrum_evidence,
    agrum_network,
    agrum_success,
    random_robot,
    random_tables,
    random_task,
)

TOL = 1e-12


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_robots=st.integers(1, 4),
       ks=st.lists(st.integers(1, 6), min_size=1, max_size=3),
       bins=st.sampled_from([(15, 3.0), (6, 5.0), (20, 2.0)]))
def test_engine_and_oracle_equal_pyagrum(seed: int, n_robots: int, ks: list[int],
                                         bins: tuple[int, float]) -> None:
    rng = np.random.default_rng(seed)
    tids = [f"T{j + 1}" for j in range(len(ks))]
    tables = random_tables(rng, ks, tids, n_cost_bins=bins[0], cost_bin_width=bins[1])
    robots = [random_robot(rng, f"R{i + 1}") for i in range(n_robots)]
    tasks = [random_task(rng, t, k) for t, k in zip(tids, ks, strict=True)]
    travel = rng.uniform(0.0, bins[0] * bins[1] * 1.3, size=(n_robots, len(tasks)))
    engine = success_rate_matrix(robots, tasks, tables, travel)
    for i, r in enumerate(robots):
        for j, t in enumerate(tasks):
            ref = agrum_success(agrum_network(t, r, tables),
                                agrum_evidence(t, r, tables, float(travel[i, j])))
            net = build_task_network(t, r, tables, robots, float(travel[i, j]))
            assert abs(engine[i, j] - ref) <= TOL, (i, j)
            assert abs(posterior_success(net) - ref) <= TOL, (i, j)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 6))
def test_oracle_marginals_equal_pyagrum_with_partial_evidence(seed: int, k: int) -> None:
    """Not only the success query: P(H=Yes | e) and P(F=Yes | e) with D or E unobserved."""
    import pyagrum as gum

    rng = np.random.default_rng(seed)
    tables = random_tables(rng, [k], ["T1"])
    robot = random_robot(rng, "R1")
    task = random_task(rng, "T1", k)
    net = build_task_network(task, robot, tables, [robot], float(rng.uniform(0, 50)))
    ev = dict(net.evidence)
    drop = str(rng.choice(["D", "E", "A"]))
    ev.pop(drop)
    # Reference network from the exported node tables: the priors matter once a root is free.
    bn = gum.BayesNet()
    for n in net.nodes:
        bn.add(gum.RangeVariable(n.name, n.label, 0, n.card - 1))
    for p, c in net.edges:
        bn.addArc(p, c)
    for n in net.nodes:
        cpt = bn.cpt(n.name)
        axes = [*n.parents, n.name]
        cpt[:] = np.ascontiguousarray(
            np.transpose(n.cpt, [axes.index(v) for v in reversed(cpt.names)]))
    ie = gum.LazyPropagation(bn)
    ie.setEvidence(ev)
    ie.makeInference()
    for node in ("H", "F", "G", "C"):
        ref = float(ie.posterior(node)[0])
        assert abs(joint_query(net, ev, {node: 0}) - ref) <= TOL, node
