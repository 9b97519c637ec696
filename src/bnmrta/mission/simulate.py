"""A whole mission in simulation: runtime + world + one agent node per robot, run to the end.

`run_mission` builds the simulated runtime (seeded network), the simulated world (which
schedules the mission's faults) and each robot's node (`assemble_robot`, as a live robot
process does), then runs the discrete-event loop until every task that can be released has been
completed, the mission stalls, or its time limit passes. The monitor only watches. The
mission file's scheduled `requests:` go out at their times through a `RequestSender` on the
same runtime, so the network loses and repeats them like every other message.

>>> from bnmrta.io.mission_file import load_mission
>>> result = run_mission(load_mission("missions/ch8_distributed.yaml"), seed=0)
>>> result.success, result.allocation_sequence()[0]
(True, {'T1': ('R3',), 'T3': ('R6',)})
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from bnmrta.agents.framework import RobotNode
from bnmrta.agents.settings import Settings
from bnmrta.core.domain import Mission
from bnmrta.core.tables import TableSet
from bnmrta.errors import InputError
from bnmrta.io.tables_file import mission_tables
from bnmrta.kb import MEMORY, KnowledgeBase
from bnmrta.mission.monitor import EventSink, Monitor
from bnmrta.mission.node import assemble_robot
from bnmrta.mission.requests import SCHEDULED, RequestSender, schedule_requests
from bnmrta.mission.result import MissionResult, mission_result
from bnmrta.runtime.sim import SimRuntime
from bnmrta.world.sim import World
from bnmrta.world.travel import GridCache


@dataclass(frozen=True)
class Pace:
    """Play the run on the wall clock (`SimRuntime.run_paced`) at `speed` simulated seconds per
    wall second, watched while it runs: `watch(runtime, world, monitor)` is called once the team
    has started (on the simulation's thread) and returns what to call every `frame` wall
    seconds. The events, and so the result, are those of the unpaced run. `halt()` true ends
    the run early (verdict "stopped")."""

    speed: float
    watch: Callable[[SimRuntime, World, Monitor], Callable[[], None]] | None = None
    frame: float = 0.1
    halt: Callable[[], bool] | None = None


@dataclass
class _Team:
    nodes: dict[str, RobotNode]
    kbs: dict[str, KnowledgeBase]


def run_mission(mission: Mission, seed: int | None = None, *,
                tables: TableSet | None = None, kb_dir: str | Path | None = None,
                on_event: EventSink | None = None,
                settings: dict[str, float] | None = None,
                crashes: Sequence[tuple[float, str]] = (),
                kills: Sequence[tuple[float, str, str]] = (),
                until: float | None = None, stall_limit: float = 300.0,
                pace: Pace | None = None,
                budget: EventBudget | None = None) -> MissionResult:
    """Simulate a mission to its end. `crashes` (time, robot) kill a robot's computer, as the
    mission's `crash` faults do; `kills` (time, robot, agent) crash one agent (its backup should
    take over). `kb_dir` keeps the robots' knowledge bases there (else in a temporary folder;
    `MEMORY`: in memory, as a campaign's many runs keep nothing of them but the result). `pace`
    plays it on the wall clock for a viewer. The run ends at the time limit (or `until`)
    whatever the agents do, and earlier when it exceeds `budget` (default
    `EventBudget.for_team`), with that as its verdict."""
    wall0 = time.perf_counter()
    seed = mission.seed if seed is None else seed
    runtime = SimRuntime(mission.network, seed=seed)
    # one grid cache for the whole simulated team and the world's robot maps (`World`)
    grids = GridCache(mission)
    world = World(mission, runtime, seed, grids=grids)
    cfg = Settings.from_mission(mission, tables or mission_tables(mission), **(settings or {}))
    monitor = Monitor(mission, runtime, on_event)
    with _closed_after(runtime, world), _kb_folder(kb_dir) as (base, kept):
        team = _assemble_team(mission, runtime, world, cfg, monitor, base, grids)
        try:
            _start(team, runtime, monitor)
            if mission.requests:
                schedule_requests(RequestSender(runtime, mission, SCHEDULED, emit=monitor.emit),
                                  mission.requests, runtime)
            scripted = [(f.at, f.robot) for f in mission.faults
                        if f.kind == "crash" and f.robot is not None]
            _schedule_crashes(team, runtime, world, monitor, [*crashes, *scripted], kills)
            on_frame = pace.watch(runtime, world, monitor) \
                if pace is not None and pace.watch is not None else None
            unfinished = _run(mission, runtime, monitor, until, stall_limit,
                              budget or EventBudget.for_team(len(mission.robots)), pace,
                              on_frame)
            end = runtime.now()
            for n in team.nodes.values():
                n.stop()
            attempts = [a for kb in team.kbs.values() for a in kb.attempts()]
        finally:
            for kb in team.kbs.values():
                kb.close()
    st = runtime.stats
    return mission_result(
        mission, seed, monitor, world, unfinished=unfinished,
        end_time=end, attempts=attempts,
        network={"sent": st.sent, "delivered": st.delivered, "dropped": st.dropped,
                 "duplicated": st.duplicated, "local": st.local},
        wall_seconds=time.perf_counter() - wall0, events_run=runtime.events_run,
        kb_dir=base if kept else None)


@contextlib.contextmanager
def _closed_after(runtime: SimRuntime, world: World) -> Iterator[None]:
    """Close the runtime and the world when the run ends, however it ends: a mission's objects
    refer to each other through the pending events and the robots' hardware, so without this
    only the cyclic collector frees them (`SimRuntime.close`)."""
    try:
        yield
    finally:
        runtime.close()
        world.close()


@contextlib.contextmanager
def _kb_folder(kb_dir: str | Path | None) -> Iterator[tuple[Path, bool]]:
    """The folder of the robots' KBs and whether it is kept (a simulated fleet's temporary KBs
    may as well live in memory, /dev/shm). A kept folder must be new or empty: a run never
    deletes or extends the knowledge bases of another (`bnmrta run` gives its staging
    folder's, `bnmrta.report.folder`)."""
    if kb_dir == MEMORY:
        yield Path(MEMORY), False
        return
    if kb_dir is not None:
        base = Path(kb_dir)
        if base.is_dir() and any(base.iterdir()):
            raise InputError(str(base), "kb_dir", "is not empty: a run writes its knowledge "
                                                  "bases into a new or empty folder")
        base.mkdir(parents=True, exist_ok=True)
        yield base, True
        return
    shm = Path("/dev/shm")
    with tempfile.TemporaryDirectory(prefix="bnmrta-mission-",
                                     dir=str(shm) if shm.is_dir() else None) as tmp:
        yield Path(tmp), False


def _assemble_team(mission: Mission, runtime: SimRuntime, world: World, cfg: Settings,
                   monitor: Monitor, base: Path, grids: GridCache) -> _Team:
    team = _Team({}, {})
    for r in mission.robots:
        path = base if str(base) == MEMORY else base / f"{r.id}.sqlite"
        robot = assemble_robot(mission, r.id, runtime, world.hardware(r.id), monitor.emit,
                               kb_path=path, settings=cfg, grids=grids, fresh=False,
                               durable=False)  # a new folder (or memory): nothing to rejoin
        team.nodes[r.id], team.kbs[r.id] = robot.node, robot.kb
    return team


def _start(team: _Team, runtime: SimRuntime, monitor: Monitor) -> None:
    for n in team.nodes.values():
        n.start()
    monitor.schedule_releases()


def _schedule_crashes(team: _Team, runtime: SimRuntime, world: World, monitor: Monitor,
                      crashes: Sequence[tuple[float, str]],
                      kills: Sequence[tuple[float, str, str]]) -> None:
    """A crash kills the robot's computer: its agents, its network, and the body's motion
    (the body stays where it is)."""
    for t, rid in crashes:
        def crash(rid: str = rid) -> None:
            team.nodes[rid].crash()
            runtime.set_node_down(rid)
            world.stop(rid)
            monitor.emit("node_crashed", {"t": runtime.now(), "robot": rid})
        runtime.call_later(t, crash)
    for t, rid, agent in kills:
        def kill(rid: str = rid, agent: str = agent) -> None:
            team.nodes[rid].agent(agent).kill()
            monitor.emit("agent_killed", {"t": runtime.now(), "robot": rid, "agent": agent})
        runtime.call_later(t, kill)


@dataclass(frozen=True)
class EventBudget:
    """What a simulated run may hold and do, so it ends whatever its agents do: at most
    `max_queued` entries on the runtime's agenda (memory) and `max_rate` events run within one
    simulated second (a storm of messages answering each other, or a loop at zero delay, would
    otherwise freeze the clock short of the time limit).

    The defaults (`for_team`) sit far above what healthy missions need: the shipped missions
    queue under 200 events and run under 500 per simulated second; the 200-robot benchmark
    queues about 5,700 and runs about 18,000 per second.

    >>> EventBudget.for_team(6)
    EventBudget(max_queued=53000, max_rate=32000)
    """

    max_queued: int
    max_rate: int

    @classmethod
    def for_team(cls, robots: int) -> EventBudget:
        return cls(max_queued=50_000 + 500 * robots, max_rate=20_000 + 2_000 * robots)


def run_bounded(runtime: SimRuntime, limit: float, budget: EventBudget,
                done: Callable[[float], str | None],
                run: Callable[[Callable[[], bool]], object] | None = None) -> str | None:
    """Run the event loop until `done(now)` gives a verdict, the clock reaches `limit` (None is
    returned) or the budget is exceeded (a verdict that says which bound and by how much).
    `run(stop)` runs the loop (default `runtime.run(until=limit, stop=stop)`; a paced one).
    The checks are the runtime's (`SimRuntime.run_bounded`: they run before every event).

    >>> rt = SimRuntime()
    >>> def spin() -> None:               # an agent answering itself at zero delay
    ...     rt.call_later(0.0, spin)
    >>> _ = rt.call_later(1.5, spin)
    >>> run_bounded(rt, 3600.0, EventBudget(max_queued=100, max_rate=1000), lambda now: None)
    'event storm: more than 1000 events within one simulated second (at t=1.50 s)'
    """
    return runtime.run_bounded(limit, budget.max_rate, budget.max_queued, done, run)


def _run(mission: Mission, runtime: SimRuntime, monitor: Monitor, until: float | None,
         stall_limit: float, budget: EventBudget, pace: Pace | None = None,
         on_frame: Callable[[], None] | None = None) -> str:
    """Run the event loop to the end of the mission; the verdict if it does not complete
    (time limit reached, stalled, stopped, an event storm)."""
    limit = mission.world.time_limit if until is None else min(mission.world.time_limit, until)

    halt = pace.halt if pace is not None else None

    def done(now: float) -> str | None:       # asked before every event
        if monitor.done:
            return ""
        if monitor.hopeless and pace is None:
            verdict = monitor.nothing_more_can_happen()
            if verdict is not None:
                return verdict
        if now - monitor.last_progress > stall_limit:
            return "stalled"
        if halt is not None and halt():
            return "stopped"
        return None
    run = None if pace is None else (
        lambda stop: runtime.run_paced(pace.speed, until=limit, stop=stop, on_frame=on_frame,
                                       frame=pace.frame))
    return run_bounded(runtime, limit, budget, done, run=run) or "time limit reached"
