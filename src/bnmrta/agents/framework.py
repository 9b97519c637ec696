"""The generic agent-based framework (Chapter 7): agents, agencies, backup agents, robot nodes.

An `Agent` has a lifecycle (created -> running -> stopped, or dead when it crashes), message
handlers on topics and timers, and touches the world only through its `RobotContext`: the
`Runtime` (messages, timers, clock), the robot's knowledge base and, for execution agents, the
robot's `Hardware`. Agents of one robot never call each other's methods; they talk over the
robot's local bus (messages addressed to their own node) or through the knowledge base, so each
could run as its own process.

An `Agency` is a real grouping (execution, information, decision-making: Secs. 7.2-7.4) that
owns how to make each of its agents, so its `BackupAgent` can take over a crucial agent that
stopped sending heartbeats by starting a fresh one (Sec. 7.5: "backup agents ... take over
essential jobs when crucial agents fail"). A fresh agent rebuilds its state from the knowledge
base, which is why agents keep what matters there.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar

from mypy_extensions import mypyc_attr

from bnmrta.agents.settings import Settings
from bnmrta.kb import KnowledgeBase
from bnmrta.runtime.base import Handler, Message, Performative, Runtime, TimerHandle
from bnmrta.world.hardware import Hardware


class AgencyKind(StrEnum):
    EXECUTION = "execution"
    INFORMATION = "information"
    DECISION = "decision-making"


class AgentState(StrEnum):
    CREATED = "created"
    RUNNING = "running"
    STOPPED = "stopped"
    DEAD = "dead"


EventSink = Callable[[str, dict[str, Any]], None]
"""Where agents report what they did for the mission timeline: (kind, data)."""


def _no_events(kind: str, data: dict[str, Any]) -> None:
    del kind, data


@dataclass
class RobotContext:
    """Everything one robot's agents share: identity, runtime, knowledge base, body, settings."""

    robot_id: str
    runtime: Runtime
    kb: KnowledgeBase
    settings: Settings
    hardware: Hardware | None = None
    emit: EventSink = _no_events
    #: live objects the agents of this node may share read-only (a grid cache, the table set)
    shared: dict[str, Any] = field(default_factory=dict)


@mypyc_attr(allow_interpreted_subclasses=True)
class Agent:
    """Base class: lifecycle, handlers, timers, sending. Subclasses override `setup`.
    (Subclasses may be plain Python when this module is compiled: `docs/compiled.md`.)"""

    name: ClassVar[str] = "agent"
    agency: ClassVar[AgencyKind] = AgencyKind.DECISION
    #: the Sec. 7.6 agents this one implements (docs/agents.md)
    thesis_names: ClassVar[tuple[str, ...]] = ()
    #: crucial agents send heartbeats to their agency's backup agent, which takes over
    crucial: ClassVar[bool] = False

    def __init__(self, ctx: RobotContext) -> None:
        self.ctx = ctx
        self.state = AgentState.CREATED
        self._timers: set[TimerHandle] = set()
        self._routes: dict[str, list[tuple[frozenset[Performative] | None, Handler]]] = {}
        self.incarnation = 0

    # ------------------------------------------------------------------ conveniences
    @property
    def endpoint(self) -> str:
        return f"{self.ctx.robot_id}/{self.name}"

    @property
    def robot_id(self) -> str:
        return self.ctx.robot_id

    @property
    def kb(self) -> KnowledgeBase:
        return self.ctx.kb

    @property
    def settings(self) -> Settings:
        return self.ctx.settings

    def now(self) -> float:
        return self.ctx.runtime.now()

    @property
    def running(self) -> bool:
        return self.state is AgentState.RUNNING

    def emit(self, kind: str, **data: Any) -> None:
        self.ctx.emit(kind, {"t": self.now(), "robot": self.robot_id, "agent": self.name, **data})

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Begin: register handlers and timers (`setup`). A crucial agent's heartbeats are
        its node's (`RobotNode._heartbeat`): they name it while it runs."""
        if self.state is not AgentState.CREATED:
            raise RuntimeError(f"{self.endpoint} cannot start from state {self.state}")
        self._set_state(AgentState.RUNNING)
        self.setup()

    def setup(self) -> None:
        """Subscribe and set timers; called once by `start`."""

    def teardown(self) -> None:
        """Clean up on an orderly stop (not called when the agent dies)."""

    def stop(self) -> None:
        if self.state is AgentState.RUNNING:
            self.teardown()
            self._release()
            self._set_state(AgentState.STOPPED)

    def kill(self) -> None:
        """Crash: no more handlers or timers, no cleanup (what a backup agent must cope with)."""
        if self.state is AgentState.RUNNING:
            self._release()
            self._set_state(AgentState.DEAD)

    def _set_state(self, state: AgentState) -> None:
        self.state = state
        _STATE_CHANGES[0] += 1

    def _release(self) -> None:
        for t in list(self._timers):
            t.cancel()
        self._timers.clear()
        self.ctx.runtime.unsubscribe(self.endpoint)
        self._routes.clear()

    # ------------------------------------------------------------------ messages
    def on(self, topic: str, handler: Handler,
           performatives: Iterable[Performative] | None = None) -> None:
        """Call `handler` for messages on `topic` (optionally only these performatives)."""
        perfs = frozenset(performatives) if performatives is not None else None
        routes = self._routes.get(topic)
        if routes is None:
            routes = self._routes[topic] = []

            def dispatch(msg: Message, routes: list[tuple[frozenset[Performative] | None,
                                                          Handler]] = routes) -> None:
                if len(routes) == 1:      # the common case: one handler on the topic
                    ps, h = routes[0]
                    if self.state is AgentState.RUNNING and (ps is None
                                                             or msg.performative in ps):
                        h(msg)
                    return
                for ps, h in list(routes):
                    if self.state is not AgentState.RUNNING:
                        return
                    if ps is None or msg.performative in ps:
                        h(msg)
            self.ctx.runtime.subscribe(self.endpoint, topic, dispatch)
        routes.append((perfs, handler))

    def send(self, performative: Performative, topic: str, content: dict[str, Any] | None = None,
             receiver: str | None = None, conversation_id: str = "",
             in_reply_to: str = "") -> None:
        """Publish a message from this agent (to the network, or to own node's agents)."""
        if self.state is not AgentState.RUNNING:
            return
        self.ctx.runtime.publish(Message(performative, self.endpoint, topic, content, receiver,
                                         conversation_id, in_reply_to))

    def local(self, topic: str, content: dict[str, Any] | None = None,
              to: str | None = None, performative: Performative = Performative.INFORM) -> None:
        """A message on the robot's local bus: to one agent (`to`) or every agent of the node
        subscribed to `topic`. Local topics are prefixed ``local/`` by convention."""
        rid = self.ctx.robot_id
        self.send(performative, f"local/{topic}", content, f"{rid}/{to}" if to else rid)

    def on_local(self, topic: str, handler: Handler) -> None:
        self.on(f"local/{topic}", handler)

    # ------------------------------------------------------------------ timers
    def after(self, delay: float, callback: Callable[[], None]) -> TimerHandle:
        """Run `callback` once after `delay`, only while this agent runs."""
        timer = _Once(self, callback)
        handle = timer.handle = self.ctx.runtime.call_later(delay, timer)
        self._timers.add(handle)
        return handle

    def every(self, period: float, callback: Callable[[], None],
              first: float | None = None) -> _Periodic:
        """Run `callback` every `period` seconds (the first time after `first`, default one
        period); cancel the returned handle to stop."""
        p = _Periodic(self, period, callback)
        p.handle = self.ctx.runtime.call_later(period if first is None else first, p)
        self._timers.add(p)
        return p

    def cancel(self, handle: TimerHandle | None) -> None:
        if handle is not None:
            handle.cancel()
            self._timers.discard(handle)


#: how many times any agent's lifecycle state changed (in this process): an agency's
#: heartbeat names the same agents until it moves
_STATE_CHANGES = [0]

class _Once:
    """An agent's one-shot timer: forgotten when it fires, run only while the agent runs."""

    __slots__ = ("agent", "callback", "handle")

    def __init__(self, agent: Agent, callback: Callable[[], None]) -> None:
        self.agent = agent
        self.callback = callback
        self.handle: TimerHandle | None = None

    def __call__(self) -> None:
        agent = self.agent
        agent._timers.discard(self.handle)
        if agent.state is AgentState.RUNNING:
            self.callback()


class _Periodic:
    """A repeating timer owned by an agent: the runtime calls it, and it sets its next firing
    before running the callback (as a chain of one-shot timers would, so the order of events
    at equal times is the same), without a one-shot wrapper per firing (the periodic timers
    are most of a simulated mission's events). The agent keeps this object, not each firing's
    handle, among its timers: stopping the agent cancels the firing due."""

    __slots__ = ("agent", "callback", "cancelled", "handle", "period")
    __deletable__ = ("agent", "callback")       # (`cancel` deletes them; for mypyc)

    def __init__(self, agent: Agent, period: float, callback: Callable[[], None]) -> None:
        self.agent = agent
        self.period = period
        self.callback = callback
        self.handle: TimerHandle | None = None
        self.cancelled = False

    def __call__(self) -> None:
        if self.cancelled:
            return
        agent = self.agent
        if agent.state is not AgentState.RUNNING:
            return
        self.handle = agent.ctx.runtime.call_later(self.period, self)
        self.callback()

    def cancel(self) -> None:
        if self.cancelled:
            return
        self.cancelled = True
        if self.handle is not None:
            self.handle.cancel()
        self.agent._timers.discard(self)
        # it never runs again: let go of the agent and its method, as an agent that keeps
        # this object (to cancel it) would otherwise make a cycle with it
        del self.agent, self.callback


AgentFactory = Callable[[RobotContext], Agent]


class Agency:
    """A named group of a robot's agents that knows how to (re)make each of them."""

    def __init__(self, kind: AgencyKind, ctx: RobotContext) -> None:
        self.kind = kind
        self.ctx = ctx
        self.agents: dict[str, Agent] = {}
        self.factories: dict[str, AgentFactory] = {}
        self.takeovers: list[tuple[float, str]] = []
        # the crucial agents that run, as counted when `_STATE_CHANGES` was `_alive_at`
        self._alive: tuple[str, ...] = ()
        self._alive_at = -1
        self._crucial: list[str] | None = None

    def add(self, cls: type[Agent]) -> Agent:
        if cls.agency is not self.kind:
            raise ValueError(f"{cls.__name__} belongs to the {cls.agency} agency, not {self.kind}")
        agent = cls(self.ctx)
        self.agents[cls.name] = agent
        self.factories[cls.name] = cls
        self._crucial = None
        self._alive_at = -1
        return agent

    def crucial(self) -> list[str]:
        """The crucial agents' names (kept: a takeover makes the same class again; asked
        every heartbeat and every backup check). Do not change the list."""
        if self._crucial is None:
            self._crucial = [n for n, a in self.agents.items() if a.crucial]
        return self._crucial

    def take_over(self, name: str) -> Agent:
        """Replace a (dead or silent) agent with a fresh instance, and start it."""
        old = self.agents[name]
        old.kill()
        new = self.factories[name](self.ctx)
        new.incarnation = old.incarnation + 1
        self.agents[name] = new
        self.takeovers.append((self.ctx.runtime.now(), name))
        new.start()
        return new

    def start(self) -> None:
        for a in list(self.agents.values()):
            if a.state is AgentState.CREATED:
                a.start()

    def running_crucial(self) -> tuple[str, ...]:
        """The crucial agents that run now (what this agency's heartbeat names): counted again
        only when some agent's lifecycle state changed since the last count."""
        if self._alive_at != _STATE_CHANGES[0]:     # an agent started, stopped or died
            agents = self.agents
            self._alive = tuple([n for n in self.crucial()
                                 if agents[n].state is AgentState.RUNNING])
            self._alive_at = _STATE_CHANGES[0]
        return self._alive

    def stop(self) -> None:
        for a in self.agents.values():
            a.stop()

    def kill(self) -> None:
        for a in self.agents.values():
            a.kill()


class BackupAgent(Agent):
    """One per agency: watches the crucial agents' heartbeats and takes over a silent one."""

    name = "backup"
    thesis_names = ("backup agent (Fig. 7.1)",)

    def __init__(self, ctx: RobotContext, agency: Agency) -> None:
        super().__init__(ctx)
        self.watched = agency
        self._kind = agency.kind.value       # (the heartbeat's key of this agency's names)
        self.last_beat: dict[str, float] = {}
        # the names of the latest heartbeat and its time, not yet written into `last_beat`:
        # the node sends the same list while the same agents run (almost every beat), so a
        # beat is one assignment and a check whose latest beat named every crucial agent in
        # time is two comparisons (heartbeats and checks are a mission's busiest events)
        self._named: list[str] | None = None
        self._named_at = 0.0

    @property
    def endpoint(self) -> str:
        return f"{self.ctx.robot_id}/backup-{self._kind}"

    def setup(self) -> None:
        now = self.now()
        for n in self.watched.crucial():
            self.last_beat[n] = now
        self.on_local("heartbeat", self._beat)
        self.every(self.settings.heartbeat_period, self._check)

    def _beat(self, msg: Message) -> None:
        names = msg.content.get(self._kind)
        if names:
            if names is not self._named:
                self._settle()
                self._named = names
            self._named_at = self.now()

    def _settle(self) -> None:
        """Write the latest beat's time for each name it had (`last_beat` is then whole)."""
        if self._named is not None:
            at = self._named_at
            for name in self._named:
                self.last_beat[str(name)] = at
            self._named = None

    def _check(self) -> None:
        now = self.now()
        timeout = self.settings.heartbeat_timeout
        crucial = self.watched.crucial()
        if now - self._named_at <= timeout and self._named == crucial:
            return              # every crucial agent was named by a beat in time
        self._settle()
        for n in crucial:
            if now - self.last_beat.get(n, now) > timeout:
                agent = self.watched.agents[n]
                self.emit("takeover", agency=self._kind, of=n,
                          state=agent.state.value, incarnation=agent.incarnation + 1)
                self.watched.take_over(n)
                self.last_beat[n] = now


class RobotNode:
    """One robot's computer: its context and three agencies, each with a backup agent.

    Every `heartbeat_period` the node sends one heartbeat on its local bus naming, agency by
    agency, each crucial agent that runs (one that died or stopped is left out, as its own
    heartbeats would stop); every backup agent reads its agency's names. That is what one
    heartbeat per agent would tell the backups, for one timer and one message per robot
    instead of one per agent (heartbeats are a simulated mission's busiest events)."""

    def __init__(self, ctx: RobotContext) -> None:
        self.ctx = ctx
        self.agencies: dict[AgencyKind, Agency] = {k: Agency(k, ctx) for k in AgencyKind}
        self.backups: dict[AgencyKind, BackupAgent] = {}
        self._pulse: TimerHandle | None = None
        # the heartbeat sent last, with the names it was made of (reused while they hold;
        # None when no crucial agent runs), as made when `_STATE_CHANGES` was `_beat_at`
        self._beat: tuple[tuple[tuple[str, ...], ...], Message | None] | None = None
        self._beat_at = -1

    @property
    def robot_id(self) -> str:
        return self.ctx.robot_id

    def add(self, cls: type[Agent]) -> Agent:
        return self.agencies[cls.agency].add(cls)

    def agent(self, name: str) -> Agent:
        for ag in self.agencies.values():
            if name in ag.agents:
                return ag.agents[name]
        raise KeyError(f"{self.robot_id} has no agent {name!r}")

    def agents(self) -> list[Agent]:
        return [a for ag in self.agencies.values() for a in ag.agents.values()]

    def start(self) -> None:
        for kind, ag in self.agencies.items():
            ag.start()
            if ag.crucial() and kind not in self.backups:
                b = BackupAgent(self.ctx, ag)
                self.backups[kind] = b
                b.start()
                if self._pulse is None:         # the first beat now, then every period
                    self._pulse = self.ctx.runtime.call_later(0.0, self._heartbeat)

    def _heartbeat(self) -> None:
        if self._beat_at != _STATE_CHANGES[0]:      # an agent started, stopped or died
            self._beat_at = _STATE_CHANGES[0]
            watched = [b.watched for b in self.backups.values()]
            alive = tuple([ag.running_crucial() for ag in watched])
            # the same message while the same agents run (most beats): nobody changes a
            # message's content, and the local bus delivers it as sent
            if self._beat is None or self._beat[0] != alive:
                rid = self.ctx.robot_id
                content = {ag.kind.value: list(names)
                           for ag, names in zip(watched, alive, strict=True) if names}
                self._beat = (alive, Message(Performative.INFORM, f"{rid}/heartbeat",
                                             "local/heartbeat", content, rid)
                              if content else None)
        if self._beat is not None and self._beat[1] is not None:
            self.ctx.runtime.publish(self._beat[1])
        self._pulse = self.ctx.runtime.call_later(self.ctx.settings.heartbeat_period,
                                                  self._heartbeat)

    def _stop_heartbeats(self) -> None:
        if self._pulse is not None:
            self._pulse.cancel()
            self._pulse = None

    def stop(self) -> None:
        self._stop_heartbeats()
        for ag in self.agencies.values():
            ag.stop()
        for b in self.backups.values():
            b.stop()

    def crash(self) -> None:
        """The computer dies: every agent, backups included, stops without cleanup."""
        self._stop_heartbeats()
        for ag in self.agencies.values():
            ag.kill()
        for b in self.backups.values():
            b.kill()
