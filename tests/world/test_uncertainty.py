"""The uncertain world's mechanisms against their configuration, and its random streams.

Each rate is measured on n independent draws (n stated in the test) and must lie within 4
standard errors of the configured value: for a proportion p that is 4 * sqrt(p (1 - p) / n),
for a Poisson count of mean mu it is 4 * sqrt(mu). A correct mechanism fails one of these
checks with probability about 6e-5 each.
"""

from __future__ import annotations

import math
import random
from typing import Any

import numpy as np
import pytest

from bnmrta.core.domain import Fault, Mission
from bnmrta.world import faults as _faults
from bnmrta.world.sim import World
from bnmrta.world.streams import Streams, _words
from bnmrta.world.uncertainty import Uncertainty

from .conftest import Loop

K = 4.0   # standard errors of every tolerance below


def within(observed: float, p: float, n: int) -> bool:
    """A proportion of n draws within K standard errors of p."""
    return abs(observed - p) <= K * math.sqrt(p * (1.0 - p) / n)


def fleet(n: int, *, skills: tuple[str, ...] = ("driving", "camera", "sensor"),
          world: dict[str, Any] | None = None, **robot: Any) -> Mission:
    """n robots on an open map, 2 in apart up the y axis; one target, where R0 stands."""
    doc: dict[str, Any] = {
        "robots": [{"id": f"R{i}", "skills": list(skills), "battery": 4.5,
                    "position": [0.0, 2.0 * i], "speed": 2.0, **robot} for i in range(n)],
        "tasks": [{"id": "T0", "skills": ["driving", "camera"], "target": [0.0, 0.0]}],
        "map": {"bounds": [[-10, -10], [500, 2.0 * n + 10]]},
        "world": {"model": "uncertain", "tick": 5.0, "time_limit": 10_000.0,
                  "fault_rates": {"robot_failure": 0.0, "skill_degradation": 0.0},
                  **(world or {})},
    }
    return Mission.model_validate(doc)


def test_conditions_are_drawn_with_their_configured_p_bad() -> None:
    n = 4000
    m = fleet(n, world={"conditions": {"p_bad": {"*": 0.1, "driving": 0.3}}})
    u = Uncertainty(m, Streams(11))
    bad_drive = sum(not u.is_good(f"R{i}", "driving") for i in range(n)) / n
    bad_camera = sum(not u.is_good(f"R{i}", "camera") for i in range(n)) / n
    assert within(bad_drive, 0.3, n) and within(bad_camera, 0.1, n)
    # a robot's own skill_condition is its P(Good): it overrides p_bad
    m2 = fleet(n, skill_condition={"camera": 0.25})
    u2 = Uncertainty(m2, Streams(11))
    assert within(sum(u2.is_good(f"R{i}", "camera") for i in range(n)) / n, 0.25, n)


def test_each_use_fails_with_the_probability_of_its_condition() -> None:
    n = 4000
    for p_bad, p_fail in ((0.0, 0.05), (1.0, 0.4)):
        m = fleet(1, world={"conditions": {"p_bad": {"*": p_bad},
                                           "use_failure": {"good": {"*": 0.05},
                                                           "bad": {"sensor": 0.4}}}})
        w = World(m, Loop(), 3)
        for _ in range(n):
            w.hardware("R0").range_scan()
        d = w.diagnostics("R0")
        assert d["uses"]["sensor"] == n
        assert within(d["faults"]["sensor"] / n, p_fail, n), (p_bad, d)
        malfunctions = [e for e in w.events if e.kind == "skill_malfunction"]
        assert len(malfunctions) == d["faults"]["sensor"]
        assert [e.data["use"] for e in malfunctions] == sorted(e.data["use"] for e in malfunctions)


def test_the_counters_snapshot_is_the_same_until_a_counter_moves() -> None:
    """`diagnostics` hands out one snapshot while nothing moved (the condition agent tells an
    unchanged one by identity) and a new one, with the new counts, after a use."""
    m = fleet(1, world={"conditions": {"use_failure": {"good": {"*": 0.5}, "bad": {"*": 0.5}}}})
    w = World(m, Loop(), 5)
    before = w.diagnostics("R0")
    assert w.diagnostics("R0") is before
    w.hardware("R0").range_scan()
    after = w.diagnostics("R0")
    assert after is not before and before["uses"] == {}
    assert after["uses"] == {"sensor": 1} and w.diagnostics("R0") is after
    for _ in range(20):       # failed uses too (p = 0.5 each: all 20 work with p 1e-6)
        w.hardware("R0").range_scan()
    last = w.diagnostics("R0")
    assert last["uses"] == {"sensor": 21} and last["faults"]["sensor"] >= 1
    assert last["faults"] == w.robots["R0"].faults and last["faults"] is not w.robots["R0"].faults


def test_a_failed_skill_never_works() -> None:
    m = fleet(1, failed_skills=["sensor"])
    w = World(m, Loop(), 0)
    for _ in range(50):
        w.hardware("R0").range_scan()
    assert w.diagnostics("R0")["faults"]["sensor"] == 50
    assert w.condition_of("R0", "sensor") == 0.0


def drive_fleet(m: Mission, length: float, seed: int) -> tuple[World, dict[str, list[bool]]]:
    lp = Loop()
    w = World(m, lp, seed)
    done: dict[str, list[bool]] = {}
    for r in m.robots:
        done[r.id] = []
        w.hardware(r.id).drive([(length, r.position[1])], done[r.id].append)
    lp.run()
    return w, done


def test_a_bad_drive_stalls_at_its_rate_per_inch() -> None:
    n, length, rate = 2000, 100.0, 0.005
    m = fleet(n, world={"conditions": {"p_bad": {"driving": 1.0},
                                       "use_failure": {"bad": {"driving": 0.0}}},
                        "stall": {"good": 0.0, "bad": rate}})
    w, done = drive_fleet(m, length, 5)
    stalled = [r for r in w.robots.values() if not r.alive]
    assert all(e.data["reason"] == "stall" for e in w.events if e.kind == "robot_failure")
    assert within(len(stalled) / n, 1.0 - math.exp(-rate * length), n)
    # where: P(stall before x | stall before L) is that of an exponential distance, e.g. L / 2
    half = sum(r.odometer < length / 2 for r in stalled) / len(stalled)
    p_half = (1.0 - math.exp(-rate * length / 2)) / (1.0 - math.exp(-rate * length))
    assert within(half, p_half, len(stalled))
    # exactly where the hazard ran out, not at the end of a tick (5 s = 10 in here)
    assert len({round(r.odometer, 6) for r in stalled}) == len(stalled)
    assert all(done[rid] == [False] for rid, r in w.robots.items() if not r.alive)
    assert all(done[rid] == [True] for rid, r in w.robots.items() if r.alive)


def test_a_good_drive_rarely_stalls() -> None:
    n, length, rate = 2000, 100.0, 0.0005
    m = fleet(n, world={"conditions": {"p_bad": {"driving": 0.0},
                                       "use_failure": {"good": {"driving": 0.0}}},
                        "stall": {"good": rate, "bad": 0.5}})
    w, _ = drive_fleet(m, length, 6)
    assert within(sum(not r.alive for r in w.robots.values()) / n,
                  1.0 - math.exp(-rate * length), n)


@pytest.mark.parametrize("p_bad,rate", [(0.0, 1.0), (1.0, 0.2)])
def test_detection_takes_an_exponential_time_of_the_cameras_rate(p_bad: float,
                                                                 rate: float) -> None:
    n, look = 3000, 1.5
    m = fleet(1, world={"detect_time": look,
                        "conditions": {"p_bad": {"camera": p_bad},
                                       "use_failure": {"good": {"camera": 0.0},
                                                       "bad": {"camera": 0.0}}},
                        "detection_rate": {"good": 1.0, "bad": 0.2},
                        "battery": {"work_drain": 0.0, "use_drain": {"*": 0.0}}})
    lp = Loop()
    w = World(m, lp, 9)
    out: list[tuple[float, bool]] = []
    for _ in range(n):
        t0 = lp.now()
        w.hardware("R0").detect_target((0.0, 0.0), lambda ok, t0=t0: out.append(
            (lp.now() - t0, ok)))
        lp.run()
    found = [dt for dt, ok in out if ok]
    assert within(len(found) / n, 1.0 - math.exp(-rate * look), n)
    assert all(dt == pytest.approx(look) for dt, ok in out if not ok)
    # a target is reported when it is spotted: P(spotted by look / 2 | spotted)
    p = (1.0 - math.exp(-rate * look / 2)) / (1.0 - math.exp(-rate * look))
    assert within(sum(dt <= look / 2 for dt in found) / len(found), p, len(found))


def test_a_camera_malfunction_answers_at_once_and_an_absent_target_is_never_found() -> None:
    m = fleet(2, world={"conditions": {"p_bad": {"camera": 0.0},
                                       "use_failure": {"good": {"camera": 1.0}}}})
    lp = Loop()
    w = World(m, lp, 0)
    out: list[tuple[float, bool]] = []
    w.hardware("R0").detect_target((0.0, 0.0), lambda ok: out.append((lp.now(), ok)))
    lp.run()
    assert out == [(0.0, False)]
    assert [e.data["reason"] for e in w.events if e.kind == "target_not_found"] == [
        "camera malfunction"]
    m2 = fleet(1, world={"conditions": {"use_failure": {"good": {"camera": 0.0},
                                                        "bad": {"camera": 0.0}}}})
    w2 = World(m2, lp, 0)
    seen: list[bool] = []
    for _ in range(20):
        w2.hardware("R0").detect_target((0.0, 20.0), seen.append)   # nothing there
    lp.run()
    assert seen == [False] * 20


def test_work_and_uses_drain_the_battery() -> None:
    m = fleet(1, world={"detect_time": 2.0, "detection_rate": {"good": 0.0, "bad": 0.0},
                        "conditions": {"use_failure": {"good": {"*": 0.0}, "bad": {"*": 0.0}}},
                        "battery": {"work_drain": 0.01, "use_drain": {"camera": 0.05}}})
    lp = Loop()
    w = World(m, lp, 0)
    w.hardware("R0").detect_target((0.0, 0.0), lambda ok: None)
    lp.run()
    assert w.robots["R0"].battery == pytest.approx(4.5 - 0.05 - 0.01 * 2.0)


def test_brown_outs_come_at_their_rate_below_the_brownout_voltage() -> None:
    n, v, rate = 2000, 2.3, 0.1      # 2.3 V is 40% of the way from 2.5 V down to 2.0 V
    h = rate * (2.5 - v) / (2.5 - 2.0)
    m = fleet(n, battery=v, world={"battery": {"brownout_voltage": 2.5, "brownout_rate": rate,
                                               "min_voltage": 2.0}})
    lp = Loop()
    w = World(m, lp, 4)
    lp.run(until=1.0 / h)
    out = [e for e in w.events if e.kind == "robot_failure"]
    assert {e.data["reason"] for e in out} == {"brownout"}
    assert within(len(out) / n, 1.0 - math.exp(-1.0), n)
    # above the brown-out level nothing happens; at the minimum voltage the robot fails
    lp2 = Loop()
    w2 = World(fleet(3, battery=2.6), lp2, 4)
    lp2.run(until=10_000.0)
    assert all(r.alive for r in w2.robots.values())
    w3 = World(fleet(1, battery=2.0), Loop(), 4)
    assert not w3.alive("R0")
    assert w3.events[-1].data["reason"] == "battery"


def test_a_falling_voltage_raises_the_brownout_hazard_as_the_robot_drives() -> None:
    # a drive from 2.45 V down at 0.002 V per inch: the hazard grows along the way
    m = fleet(400, battery=2.45, battery_drain=0.002,
              world={"battery": {"brownout_voltage": 2.5, "brownout_rate": 1.0},
                     "stall": {"good": 0.0, "bad": 0.0}, "tick": 0.25,
                     "conditions": {"use_failure": {"good": {"*": 0.0}, "bad": {"*": 0.0}}}})
    w, _ = drive_fleet(m, 200.0, 8)
    odo = sorted(r.odometer for r in w.robots.values() if not r.alive)
    assert len(odo) == 400          # by 2.0 V (225 in) every robot is gone
    reasons = {e.data["reason"] for e in w.events if e.kind == "robot_failure"}
    assert reasons <= {"brownout", "battery"}
    # P(survive x inches) = exp(-∫ h), h(x) = (0.05 + 0.002 x) / 0.5 per second, 0.5 s/inch
    x = 20.0
    p_gone = 1.0 - math.exp(-(0.05 * x + 0.001 * x * x))
    assert within(sum(o < x for o in odo) / 400, p_gone, 400)


def test_random_faults_arrive_at_their_rates() -> None:
    n, horizon = 3000, 100.0
    m = fleet(n, world={"time_limit": horizon,
                        "fault_rates": {"robot_failure": 0.002, "skill_degradation": 0.003}})
    faults = _faults.random_faults(m, Streams(2))
    failures = [f for f in faults if f.kind == "robot_failure"]
    assert within(len(failures) / n, 1.0 - math.exp(-0.002 * horizon), n)
    degr = [f for f in faults if f.kind == "skill_degradation"]
    mu = 0.003 * horizon * n * 3                       # 3 skills per robot
    assert abs(len(degr) - mu) <= K * math.sqrt(mu)
    assert all(f.condition == 0.0 and 0.0 <= f.at < horizon for f in degr)
    assert [f.at for f in faults] == sorted(f.at for f in faults)


def test_random_obstacles_land_on_free_places() -> None:
    horizon, rate = 2000.0, 0.05
    doc = fleet(3).model_dump(mode="json")
    doc["map"] = {"bounds": [[0, 0], [60, 60]],
                  "obstacles": [{"min": [20, 20], "max": [40, 40]}]}
    doc["world"].update(time_limit=horizon, fault_rates={"robot_failure": 0.0,
                                                         "skill_degradation": 0.0,
                                                         "obstacle": rate,
                                                         "obstacle_size": [4, 3]})
    m = Mission.model_validate(doc)
    obs = [f.obstacle for f in _faults.random_faults(m, Streams(1)) if f.obstacle is not None]
    mu = rate * horizon                         # placements can fail once the map fills up
    assert 10 < len(obs) <= mu + K * math.sqrt(mu)
    points = [r.position for r in m.robots] + [t.target for t in m.tasks]
    assert len(points) == 4
    for i, b in enumerate(obs):
        assert (b.max[0] - b.min[0], b.max[1] - b.min[1]) == pytest.approx((4, 3))
        assert b.min[0] >= 0 and b.max[0] <= 60 and b.min[1] >= 0 and b.max[1] <= 60
        assert not (b.min[0] <= 40 and b.max[0] >= 20 and b.min[1] <= 40 and b.max[1] >= 20)
        assert not any(b.min[0] - 1 <= x <= b.max[0] + 1 and b.min[1] - 1 <= y <= b.max[1] + 1
                       for x, y in points)
        for c in obs[:i]:
            assert not (b.min[0] <= c.max[0] and c.min[0] <= b.max[0]
                        and b.min[1] <= c.max[1] and c.min[1] <= b.max[1])


def test_random_faults_happen_in_the_world_on_time() -> None:
    m = fleet(20, world={"time_limit": 500.0,
                         "fault_rates": {"robot_failure": 0.004, "skill_degradation": 0.004}})
    lp = Loop()
    w = World(m, lp, 3)
    lp.run(until=500.0)
    want = _faults.random_faults(m, Streams(3))
    got = [e for e in w.events if e.kind in ("robot_failure", "skill_degradation")]
    assert [(e.t, e.kind, e.robot) for e in got] == [(f.at, f.kind, f.robot) for f in want]
    assert {e.data["reason"] for e in got if e.kind == "robot_failure"} == {"random"}
    for e in got:
        if e.kind == "skill_degradation":
            assert e.data["state"] == "bad" and w.condition_of(str(e.robot),
                                                               e.data["skill"]) in (0.0, 0.001)


def test_a_scripted_degradation_draws_the_new_condition() -> None:
    n = 2000
    m = fleet(n, world={"conditions": {"p_bad": {"camera": 0.0}}})
    m = m.model_copy(update={"faults": tuple(
        Fault(at=1.0, kind="skill_degradation", robot=f"R{i}", skill="camera", condition=0.3)
        for i in range(n))})
    lp = Loop()
    w = World(m, lp, 0)
    lp.run(until=2.0)
    assert within(sum(w.condition_of(f"R{i}", "camera") == 1.0 for i in range(n)) / n, 0.3, n)


def test_the_uncertain_world_has_no_self_test() -> None:
    m = fleet(2, world={"conditions": {"p_bad": {"*": 1.0}}})
    w = World(m, Loop(), 0)
    hw = w.hardware("R0")
    assert w.condition_of("R0", "camera") == 0.0          # the truth, for reports
    assert all(hw.skill_condition(s) is None for s in ("driving", "camera", "sensor"))
    w.fail_robot("R0")
    assert hw.skill_condition("driving") == pytest.approx(0.001)   # it knows it cannot move
    conds = [e for e in w.events if e.kind == "hidden_conditions"]
    assert [e.robot for e in conds] == ["R0", "R1"]
    assert conds[0].data["conditions"] == {"driving": "bad", "camera": "bad", "sensor": "bad"}


def world_trace(seed: int) -> list[dict[str, Any]]:
    """Six robots shuttling and looking between targets at x = 0 and x = 40, with random
    faults of every kind."""
    doc = fleet(6, world={"time_limit": 300.0, "tick": 0.25,
                          "fault_rates": {"robot_failure": 0.002, "skill_degradation": 0.003,
                                          "obstacle": 0.02}}).model_dump(mode="json")
    doc["tasks"] = [{"id": f"T{i}{end}", "skills": ["driving", "camera"], "target": [x, 2 * i]}
                    for i in range(6) for end, x in (("a", 0.0), ("b", 40.0))]
    m = Mission.model_validate(doc)
    lp = Loop()
    w = World(m, lp, seed)
    for r in m.robots:
        hw = w.hardware(r.id)

        def again(ok: bool, hw: Any = hw, y: float = r.position[1]) -> None:
            if hw.alive() and lp.now() < 250.0:
                hw.detect_target((hw.pose()[0], y), lambda ok: hw.drive(
                    [(40.0 - hw.pose()[0], y)], again))
        hw.drive([(40.0, r.position[1])], again)
    lp.run(until=300.0)
    return [e.as_dict() for e in w.events]


def test_the_seed_determines_the_uncertain_world() -> None:
    a = world_trace(21)
    assert a == world_trace(21)
    assert a != world_trace(22)
    kinds = {e["kind"] for e in a}
    assert {"hidden_conditions", "skill_malfunction", "target_found"} <= kinds


def test_streams_do_not_depend_on_each_other() -> None:
    a, b = Streams(5), Streams(5)
    first = [a.get("use", "R1", "camera").random() for _ in range(3)]
    for name in (("use", "R2", "camera"), ("look", "R1"), ("use", "R1", "driving")):
        b.get(*name).random(10)
    assert [b.get("use", "R1", "camera").random() for _ in range(3)] == first
    assert Streams(6).get("use", "R1", "camera").random() != first[0]
    with pytest.raises(ValueError):
        Streams(-1)


def test_streams_are_their_seed_sequences_generators_whatever_was_made_before() -> None:
    """Streams of many seeds and names, made in a shuffled order and made again (their seeds
    kept for the process by then): each gives the numbers of a generator made plainly from
    `SeedSequence(seed, spawn_key=the name's words)`."""
    rng = random.Random(4)
    names = [("use", f"R{i}", s) for i in range(4) for s in ("camera", "driving")] + [
        ("look", "R1"), ("fault", "obstacle")]
    jobs = [(seed, name) for seed in (0, 1, 7, 2**40) for name in names] * 2
    rng.shuffle(jobs)
    for seed, name in jobs:
        key = tuple(w for part in name for w in _words(part))
        plain = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))
        g = Streams(seed).get(*name)
        assert g.random(5).tolist() == plain.random(5).tolist()
        assert g.bit_generator.state == plain.bit_generator.state
        assert float(g.exponential()) == float(plain.exponential())


def test_uses_drawn_ahead_answer_as_one_draw_a_use() -> None:
    """Uses of three robots' skills interleaved at random, past several batches of draws,
    with conditions degraded on the way: each answer is the plain one, one draw of the use
    stream per use against the failure probability of the condition at the time."""
    m = fleet(3, world={"conditions": {"p_bad": {"*": 0.5},
                                       "use_failure": {"good": {"*": 0.3},
                                                       "bad": {"*": 0.6}}}})
    u, plain = Uncertainty(m, Streams(8)), Streams(8)
    rng = random.Random(3)
    worked = 0
    for k in range(3000):
        robot, skill = f"R{rng.randrange(3)}", rng.choice(["driving", "camera"])
        if k % 500 == 499:
            u.degrade(robot, skill, 0.5)
        want = float(plain.get("use", robot, skill).random()) >= u.use_failure(robot, skill)
        assert u.use(robot, skill) is want
        worked += want
    assert 1000 < worked < 2500


def failing_uses(events: list[dict[str, Any]]) -> dict[tuple[str, str], list[int]]:
    out: dict[tuple[str, str], list[int]] = {}
    for e in events:
        if e["kind"] == "skill_malfunction":
            out.setdefault((e["robot"], e["skill"]), []).append(int(e["use"]))
    return out


def test_two_allocations_of_one_mission_see_the_same_world() -> None:
    """Common random numbers: Chapter 9's mission in the uncertain world, allocated by the
    expert tables and by tables that prefer far robots (another allocation from the first
    process on). Both runs draw the same hidden conditions and random faults, and the k-th use
    of a robot's skill fails in one run exactly when it fails in the other."""
    from bnmrta.core.tables import expert_tables
    from bnmrta.io.mission_file import load_mission
    from bnmrta.mission import run_mission

    from .conftest import MISSIONS

    base = load_mission(MISSIONS / "ch9_search_and_rescue.yaml")
    m = base.model_copy(update={"cpts": "expert", "world": base.world.model_copy(update={
        "model": "uncertain",
        "fault_rates": base.world.fault_rates.model_copy(update={"robot_failure": 0.005,
                                                                 "skill_degradation": 0.002})})})
    ex = expert_tables()
    far = ex.with_tables(name="far", f={"*": ex.f["*"][::-1].copy()})
    compared = 0
    for seed in (1, 3):
        a, b = run_mission(m, seed=seed, tables=ex), run_mission(m, seed=seed, tables=far)
        assert a.allocation_sequence()[0] != b.allocation_sequence()[0]

        def fixed(r: Any) -> list[Any]:
            return [(e["robot"], e["conditions"]) for e in r.events
                    if e["kind"] == "hidden_conditions"]
        assert fixed(a) == fixed(b) and len(fixed(a)) == 6
        fa, fb = failing_uses(a.events), failing_uses(b.events)
        degraded = {(e["robot"], e["skill"]) for r in (a, b) for e in r.events
                    if e["kind"] == "skill_degradation"}
        for key in (set(fa) & set(fb)) - degraded:
            upto = min(fa[key][-1], fb[key][-1])
            assert [u for u in fa[key] if u <= upto] == [u for u in fb[key] if u <= upto], key
            compared += sum(u <= upto for u in fa[key])
    assert compared >= 10
