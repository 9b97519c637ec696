"""Agents, agencies and backup agents: lifecycle, handlers, timers, takeover."""

from __future__ import annotations

from typing import Any

import pytest

from bnmrta.agents.framework import Agency, AgencyKind, Agent, AgentState, RobotContext, RobotNode
from bnmrta.agents.settings import Settings
from bnmrta.io.tables_file import mission_tables
from bnmrta.kb import KnowledgeBase
from bnmrta.runtime.base import Message, Performative
from bnmrta.runtime.sim import SimRuntime
from tests.mission.conftest import mission


class Echo(Agent):
    name = "echo"
    agency = AgencyKind.INFORMATION
    crucial = True

    def setup(self) -> None:
        self.got: list[Any] = []
        self.ticks = 0
        self.on("ping", lambda m: self.got.append(m.content["n"]), [Performative.REQUEST])
        self.on_local("hello", lambda m: self.got.append(("local", m.sender)))
        self.every(1.0, self._tick)

    def _tick(self) -> None:
        self.ticks += 1


@pytest.fixture
def ctx() -> Any:
    m = mission("ch8_distributed")
    rt = SimRuntime()
    events: list[tuple[str, dict[str, Any]]] = []
    kb = KnowledgeBase(robot_id="R1")
    c = RobotContext("R1", rt, kb, Settings.from_mission(m, mission_tables(m)),
                     emit=lambda k, d: events.append((k, d)))
    c.shared["events"] = events
    yield c
    kb.close()


def _ping(rt: SimRuntime, n: int, perf: Performative = Performative.REQUEST) -> None:
    rt.publish(Message(perf, "R2/x", "ping", {"n": n}))


def test_lifecycle_handlers_and_timers_only_while_running(ctx: RobotContext) -> None:
    rt = ctx.runtime
    assert isinstance(rt, SimRuntime)
    a = Echo(ctx)
    assert a.state is AgentState.CREATED
    _ping(rt, 0)
    rt.run(until=0.5)
    a.start()
    with pytest.raises(RuntimeError):
        a.start()
    _ping(rt, 1)
    _ping(rt, 2, Performative.INFORM)      # filtered by performative
    rt.run(until=3.5)
    assert a.got == [1] and a.ticks == 3
    a.stop()
    assert a.state is AgentState.STOPPED
    _ping(rt, 3)
    rt.run(until=10.0)
    assert a.got == [1] and a.ticks == 3


def test_local_bus_stays_on_the_node(ctx: RobotContext) -> None:
    rt = ctx.runtime
    assert isinstance(rt, SimRuntime)
    a = Echo(ctx)
    a.start()
    other = RobotContext("R2", rt, ctx.kb, ctx.settings)
    b = Echo(other)
    b.start()
    sender = Echo(ctx)
    sender.name = "sender"   # type: ignore[misc]
    sender.start()
    sender.local("hello")
    rt.run(until=0.1)
    assert a.got == [("local", "R1/sender")] and b.got == []


def test_killed_agent_is_silent_and_its_backup_takes_over(ctx: RobotContext) -> None:
    rt = ctx.runtime
    assert isinstance(rt, SimRuntime)
    node = RobotNode(ctx)
    first = node.add(Echo)
    node.start()
    assert AgencyKind.INFORMATION in node.backups
    rt.run(until=2.0)
    first.kill()
    assert first.state is AgentState.DEAD
    rt.run(until=2.0 + ctx.settings.heartbeat_timeout + 2 * ctx.settings.heartbeat_period)
    fresh = node.agent("echo")
    assert fresh is not first and fresh.state is AgentState.RUNNING and fresh.incarnation == 1
    events = ctx.shared["events"]
    ((_, data),) = [e for e in events if e[0] == "takeover"]
    assert data["of"] == "echo" and data["state"] == "dead"
    assert 2.0 + ctx.settings.heartbeat_timeout <= data["t"] <= 2.0 + \
        ctx.settings.heartbeat_timeout + ctx.settings.heartbeat_period + 1e-9
    _ping(rt, 7)
    rt.run(until=rt.now() + 0.1)
    assert isinstance(fresh, Echo) and isinstance(first, Echo)
    assert fresh.got == [7] and first.got == []


def test_a_healthy_agent_is_never_taken_over(ctx: RobotContext) -> None:
    rt = ctx.runtime
    assert isinstance(rt, SimRuntime)
    node = RobotNode(ctx)
    node.add(Echo)
    node.start()
    rt.run(until=30.0)
    assert not [e for e in ctx.shared["events"] if e[0] == "takeover"]


def test_agencies_refuse_agents_of_another_agency(ctx: RobotContext) -> None:
    ag = Agency(AgencyKind.EXECUTION, ctx)
    with pytest.raises(ValueError, match="information"):
        ag.add(Echo)


def test_crash_stops_every_agent_without_cleanup(ctx: RobotContext) -> None:
    node = RobotNode(ctx)
    node.add(Echo)
    node.start()
    node.crash()
    assert all(a.state is AgentState.DEAD for a in node.agents())
    assert all(b.state is AgentState.DEAD for b in node.backups.values())


def test_periodic_timers_keep_the_order_of_one_shot_chains(ctx: RobotContext) -> None:
    """A periodic timer sets its next firing before its callback runs: at equal times the
    timers run in the order a chain of one-shot timers re-armed the same way would give."""
    rt = ctx.runtime
    assert isinstance(rt, SimRuntime)
    out: list[tuple[float, str]] = []
    a = Echo(ctx)
    a.start()

    def chain(name: str, period: float) -> None:
        def fire() -> None:
            rt.call_later(period, fire)
            out.append((rt.now(), name))
        rt.call_later(period, fire)
    a.every(0.5, lambda: out.append((rt.now(), "p")))
    chain("c", 0.5)
    slow = a.every(1.0, lambda: out.append((rt.now(), "q")), first=0.0)
    rt.run(until=1.0)
    # q re-armed for 1.0 at 0.0, before p and c re-armed at 0.5: it runs first at 1.0
    assert out == [(0.0, "q"), (0.5, "p"), (0.5, "c"), (1.0, "q"), (1.0, "p"), (1.0, "c")]
    a.cancel(slow)
    out.clear()
    rt.run(until=2.0)
    assert out == [(1.5, "p"), (1.5, "c"), (2.0, "p"), (2.0, "c")]
    a.kill()
    out.clear()
    rt.run(until=3.0)
    assert out == [(2.5, "c"), (3.0, "c")]


class Echo2(Echo):
    name = "echo2"


def test_heartbeats_name_the_running_crucial_agents_as_they_change(ctx: RobotContext) -> None:
    """The agency counts its running agents again whenever any agent's state changed: a killed
    agent leaves the next beat, its fresh replacement joins it."""
    rt = ctx.runtime
    assert isinstance(rt, SimRuntime)
    beats: list[tuple[float, tuple[str, ...]]] = []
    rt.subscribe("R1/spy", "local/heartbeat",
                 lambda m: beats.append((rt.now(), tuple(m.content["information"]))))
    node = RobotNode(ctx)
    node.add(Echo)
    second = node.add(Echo2)
    node.start()
    rt.run(until=2.5)
    second.kill()
    rt.run(until=2.5 + ctx.settings.heartbeat_timeout + 2 * ctx.settings.heartbeat_period)
    takeover = next(d["t"] for k, d in ctx.shared["events"] if k == "takeover")
    both, alone = ("echo", "echo2"), ("echo",)
    assert [a for t, a in beats if t < 2.5] == [both] * 3            # t = 0, 1, 2
    assert {a for t, a in beats if 2.5 < t < takeover} == {alone}
    after = [a for t, a in beats if t > takeover]
    assert after and set(after) == {both}


class Worker(Agent):
    name = "worker"
    agency = AgencyKind.EXECUTION
    crucial = True


def test_one_heartbeat_per_node_names_each_agencys_agents_for_its_own_backup(
        ctx: RobotContext) -> None:
    """One message a period for the whole node; each backup reads only its agency's names, so
    an execution agent that dies is taken over by the execution backup alone, at the first
    check more than `heartbeat_timeout` after its last beat."""
    rt = ctx.runtime
    assert isinstance(rt, SimRuntime)
    beats: list[tuple[float, dict[str, list[str]]]] = []
    rt.subscribe("R1/spy", "local/heartbeat", lambda m: beats.append((rt.now(), m.content)))
    node = RobotNode(ctx)
    node.add(Echo)
    worker = node.add(Worker)
    node.start()
    rt.run(until=1.5)
    assert beats == [(0.0, {"execution": ["worker"], "information": ["echo"]}),
                     (1.0, {"execution": ["worker"], "information": ["echo"]})]
    worker.kill()
    rt.run(until=8.0)
    takeovers = [(d["t"], d["agency"], d["of"]) for k, d in ctx.shared["events"]
                 if k == "takeover"]
    # last beat naming the worker at t = 1; checks every second; 3.5 s of silence: t = 5
    assert takeovers == [(5.0, "execution", "worker")]
    assert [c for t, c in beats if 1.5 < t < 5.0] == [{"information": ["echo"]}] * 3
    assert all(c == {"execution": ["worker"], "information": ["echo"]}
               for t, c in beats if t > 5.0)
    node.crash()
    n = len(beats)
    rt.run(until=12.0)
    assert len(beats) == n              # a dead computer sends no heartbeat


class Echo3(Echo):
    name = "echo3"


def test_a_backup_decides_as_if_every_beat_were_written_down(ctx: RobotContext) -> None:
    """The backup keeps the latest beat's names unwritten while the node repeats them; its
    takeovers are those of the plain rule (each beat stamps each name it has; a check takes
    over every crucial agent silent for more than `heartbeat_timeout`, then counts it as just
    heard), over 400 random beats and checks: repeated lists, new lists, partial and empty
    beats, checks at random times."""
    import dataclasses
    import random

    rt = ctx.runtime
    assert isinstance(rt, SimRuntime)
    ctx.settings = dataclasses.replace(ctx.settings, heartbeat_period=1e9)   # checks by hand
    agency = Agency(AgencyKind.INFORMATION, ctx)
    for cls in (Echo, Echo2, Echo3):
        agency.add(cls)
    agency.start()
    from bnmrta.agents.framework import BackupAgent
    backup = BackupAgent(ctx, agency)
    backup.start()
    crucial = agency.crucial()
    timeout = ctx.settings.heartbeat_timeout
    plain = {n: 0.0 for n in crucial}
    rng = random.Random(7)
    t, names = 0.0, list(crucial)
    expected: list[tuple[float, str]] = []
    for _ in range(400):
        t += rng.choice((0.0, 0.5, 1.0, 1.0, 2.0, 4.0))
        rt.run(until=t)
        if rng.random() < 0.6:
            r = rng.random()
            if r < 0.15:
                names = [n for n in crucial if rng.random() < 0.5]     # a new list
            elif r < 0.25:
                names = list(crucial)
            content = {"information": names} if names or rng.random() < 0.5 else {}
            backup._beat(Message(Performative.INFORM, "R1/heartbeat", "local/heartbeat",
                                 content, "R1"))
            for n in content.get("information", []):
                plain[n] = t
        else:
            backup._check()
            for n in crucial:
                if t - plain.get(n, t) > timeout:
                    expected.append((t, n))
                    plain[n] = t
    got = [(d["t"], d["of"]) for k, d in ctx.shared["events"] if k == "takeover"]
    assert len(expected) > 20 and got == expected
