"""The world of a live mission as its own process: the simulated world served to the robot
processes (`HardwareServer`), and the mission's monitor.

It waits until every robot sees the whole team (or the start timeout), starts the mission for
all of them at once, collects their agents' events into the same `Monitor` a simulated run
uses, ends the mission when it is over, and gathers the robots' attempts from their reports.
`run_world` is the whole process; `WorldOutcome.result` is the same `MissionResult` as
`bnmrta run` gives. The mission file's scheduled `requests:` go out from here at their mission
times (endpoint ``operator/scheduled``), as the simulated runner sends them; a task added at run
time gets its target in the served world.
"""

from __future__ import annotations

import functools
import json
import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bnmrta.core.domain import Mission, Task
from bnmrta.io.files import write_atomic
from bnmrta.mission.monitor import EventSink, Monitor
from bnmrta.mission.protocol import (
    CONTROL,
    MONITOR,
    START_LEAD,
    MissionClock,
    mission_key,
    plain,
    robot_control,
)
from bnmrta.mission.requests import SCHEDULED, RequestSender, schedule_requests
from bnmrta.mission.result import MissionResult, mission_result
from bnmrta.mission.session import load_live_mission, on_signals, team_key, transport
from bnmrta.runtime.base import Message, Performative, TimerHandle, node_of
from bnmrta.runtime.live import LiveRuntime
from bnmrta.serve.live import WorldConsole
from bnmrta.topics import CRASH, END, EVENTS, LIVELINESS, READY, REPORT, START, WORLD_NODE
from bnmrta.world.remote import HardwareServer
from bnmrta.world.sim import World

log = logging.getLogger("bnmrta.live")


@dataclass
class WorldOutcome:
    """What the world process saw, beyond the report: for `launch`, tests and benchmarks."""

    result: MissionResult
    reports: dict[str, dict[str, Any]] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    started_at: float = 0.0
    joined: dict[str, list[float]] = field(default_factory=dict)
    crashed: dict[str, list[float]] = field(default_factory=dict)


class WorldProcess:
    """The simulated world served to robot processes, and the mission's monitor."""

    def __init__(self, mission: Mission, rt: LiveRuntime, *, seed: int | None = None,
                 on_event: EventSink | None = None,
                 start_timeout: float = 120.0, stall_limit: float = 300.0,
                 wall_limit: float | None = None, report_wait: float = 5.0) -> None:
        self.mission, self.rt = mission, rt
        self.seed = mission.seed if seed is None else seed
        self.on_event = on_event
        self.robots = [r.id for r in mission.robots]
        self.start_timeout, self.stall_limit = start_timeout, stall_limit
        self.wall_limit = wall_limit
        self.report_wait = report_wait
        self.ready: dict[str, set[str]] = {}
        self.alive: set[str] = set()
        self.started = False
        self.done = threading.Event()
        self.verdict = ""
        self.reports: dict[str, dict[str, Any]] = {}
        self.joined: dict[str, list[float]] = {}
        self.crashed: dict[str, list[float]] = {}
        self.extra_events: list[dict[str, Any]] = []
        self.world: World | None = None
        self.server: HardwareServer | None = None
        self.monitor: Monitor | None = None
        self.requests: RequestSender | None = None
        self._ending = False
        self._end_time = 0.0
        #: called on the loop when the mission ends, before the robots are told (a console's
        #: last frame)
        self.before_end: list[Callable[[], None]] = []
        self._wall0 = time.monotonic()
        self._start_timer: TimerHandle | None = None
        rt.subscribe(CONTROL, READY, self._on_ready)
        rt.subscribe(CONTROL, REPORT, self._on_report)
        rt.subscribe(CONTROL, LIVELINESS, self._on_presence)
        rt.subscribe(MONITOR, EVENTS, self._on_event)

    @property
    def ending(self) -> bool:
        """The mission has ended (`end` was called): the verdict is known."""
        return self._ending

    def begin(self) -> None:
        """Arm the start timeout (called on the loop once the runtime runs)."""
        self._start_timer = self.rt.call_later(self.start_timeout * self.rt.speed,
                                               self._start_anyway)

    # presence and start

    def _on_presence(self, msg: Message) -> None:
        node, alive = str(msg.content["node"]), bool(msg.content["alive"])
        if node not in self.robots:
            return
        t = max(0.0, self.rt.now())
        if alive:
            self.alive.add(node)
            if self.started:
                self.joined.setdefault(node, []).append(t)
                self._note("node_rejoined", robot=node)
                if self.server is not None:
                    self.server.push(node, force=True)
                self._send_start(node)
        else:
            self.alive.discard(node)
            self.ready.pop(node, None)
            if self.started:
                self.crashed.setdefault(node, []).append(t)
                self._note("node_crashed", robot=node)

    def _note(self, kind: str, **data: Any) -> None:
        ev = {"kind": kind, "t": max(0.0, self.rt.now()), **data}
        if self.monitor is not None:
            self.monitor.emit(kind, {k: v for k, v in ev.items() if k != "kind"})
        else:
            self.extra_events.append(ev)

    def _on_ready(self, msg: Message) -> None:
        rid = node_of(msg.sender)
        if rid not in self.robots:
            return
        self.ready[rid] = set(msg.content.get("sees", []))
        if not self.started:
            team = set(self.robots) | {WORLD_NODE}
            if all(team <= self.ready.get(r, set()) for r in self.robots):
                self._start()

    def _start_anyway(self) -> None:
        if self.started:
            return
        if not self.alive:
            self.end(f"no robot joined within {self.start_timeout:g} s", final=True)
            return
        missing = sorted(set(self.robots) - self.alive)
        log.warning("world: starting without %s (not joined within %g s)",
                    ", ".join(missing), self.start_timeout)
        self._start()

    def _start(self) -> None:
        self.started = True
        if self._start_timer is not None:
            self._start_timer.cancel()
        self.rt.set_clock(time.time() + START_LEAD)
        clock = MissionClock(self.rt)
        self.world = World(self.mission, clock, self.seed)
        self.server = HardwareServer(self.rt, self.world)
        self.monitor = Monitor(self.mission, clock, self.on_event)
        for ev in self.extra_events:
            self.monitor.emit(ev["kind"], {k: v for k, v in ev.items() if k != "kind"})
        self.monitor.schedule_releases()
        for f in self.mission.faults:
            if f.kind == "crash" and f.robot is not None:
                clock.call_later(f.at, functools.partial(self._crash, f.robot))
        if self.mission.requests:
            self.requests = RequestSender(self.rt, self.mission, SCHEDULED,
                                          emit=self.monitor.emit)
            schedule_requests(self.requests, self.mission.requests, clock)
        for rid in self.robots:
            self.server.push(rid, force=True)
        self._send_start(None)
        self._wall0 = time.monotonic()
        clock.call_later(0.0, self._watch)
        log.info("world: mission %s starts (robots %s)", self.mission.name,
                 ", ".join(sorted(self.alive)))

    def _crash(self, rid: str) -> None:
        """A scripted `crash` fault: the robot's process is told to die at once (SIGKILL, no
        cleanup); the world has stopped its body (`world.faults`), and liveliness tells the
        team it is gone, as after any kill -9."""
        if self._ending:
            return
        log.info("world: crash fault: %s's computer dies", rid)
        self.rt.publish(Message(Performative.INFORM, CONTROL, CRASH, {"robot": rid},
                                receiver=robot_control(rid)))

    def _send_start(self, rid: str | None) -> None:
        self.rt.publish(Message(Performative.INFORM, CONTROL, START,
                                {"epoch": self.rt.epoch, "speed": self.rt.speed},
                                receiver=None if rid is None else robot_control(rid)))

    # the mission

    def _on_event(self, msg: Message) -> None:
        """One event (a console's request sender) or a robot's batch of them, `{"events":
        [...]}` in the order they happened (`RobotProcess._emit`)."""
        batch = msg.content.get("events")
        for ev in batch if isinstance(batch, list) else [msg.content]:
            if self.monitor is None or self._ending:
                return
            if isinstance(ev, dict):
                self._take_event(dict(ev))

    def _take_event(self, data: dict[str, Any]) -> None:
        assert self.monitor is not None
        kind = str(data.pop("kind", "event"))
        if kind == "task_added" and self.world is not None and \
                str(data.get("task")) not in self.monitor.added:
            self.world.add_targets([Task.model_validate(data["spec"])])
        self.monitor.emit(kind, data)

    def _watch(self) -> None:
        if self._ending or self.monitor is None:
            return
        m = self.monitor
        now = self.rt.now()
        if m.done:
            self.end("all tasks completed")
        elif now - m.last_progress > self.stall_limit:
            self.end("stalled")
        elif now >= self.mission.world.time_limit:
            self.end("time limit reached")
        elif self.wall_limit is not None and time.monotonic() - self._wall0 > self.wall_limit:
            self.end(f"wall-clock limit of {self.wall_limit:g} s reached")
        else:
            self.rt.call_later(0.5, self._watch)

    def end(self, verdict: str, final: bool = False) -> None:
        """End the mission (on the loop thread): tell the robots, wait for their reports."""
        if self._ending:
            return
        self._ending = True
        self.verdict = verdict
        self._end_time = max(0.0, self.rt.now())
        for hook in self.before_end:
            hook()
        if self.server is not None:
            self.server.stop()
        self.rt.publish(Message(Performative.INFORM, CONTROL, END, {"verdict": verdict}))
        if final:
            self._close()
        else:
            self.rt.call_later(self.report_wait * self.rt.speed, self._close)

    def _on_report(self, msg: Message) -> None:
        rid = node_of(msg.sender)
        if not self._ending or rid not in self.robots:
            return
        self.reports[rid] = dict(msg.content)
        if set(self.reports) >= self.alive:
            self._close()

    def _close(self) -> None:
        if not self.done.is_set():
            self.done.set()
            self.rt.stop()

    def outcome(self) -> WorldOutcome:
        """The mission result (call once the loop stopped)."""
        attempts = [a for r in self.reports.values() for a in r.get("attempts", [])]
        sent = sum(int(r.get("published", 0)) for r in self.reports.values())
        rejected: dict[str, int] = dict(self.rt.verifier.rejected)
        for r in self.reports.values():
            for k, v in r.get("rejected", {}).items():
                rejected[k] = rejected.get(k, 0) + int(v)
        result = mission_result(
            self.mission, self.seed, self.monitor, self.world, unfinished=self.verdict,
            end_time=self._end_time, attempts=attempts,
            network={"sent": sent + self.rt.published, "delivered": self.rt.received,
                     "dropped": 0, "duplicated": 0, "local": 0,
                     "rejected": sum(rejected.values())},
            wall_seconds=time.monotonic() - self._wall0)
        return WorldOutcome(result=result, reports=self.reports, rejected=rejected,
                            started_at=self.rt.epoch, joined=self.joined, crashed=self.crashed)


def write_live_summary(outcome: WorldOutcome, path: Path) -> None:
    """`live.json`: the allocation sequence and what only a live run has (crashes, rejects)."""
    r = outcome.result
    doc = {"mission": r.mission.name, "success": r.success, "verdict": r.verdict,
           "end_time": r.end_time, "wall_seconds": r.wall_seconds,
           "allocation_sequence": [{t: list(rs) for t, rs in step.items()}
                                   for step in r.allocation_sequence()],
           "processes": len(r.processes), "epoch": outcome.started_at,
           "crashed": outcome.crashed, "rejoined": outcome.joined,
           "rejected": outcome.rejected,
           "auctioneers": [p.auctioneer for p in r.processes],
           "completed": r.completed}
    write_atomic(path, json.dumps(plain(doc), indent=1) + "\n")


def run_world(mission_path: str | Path, *, listen: Sequence[str] | None = None,
              connect: Sequence[str] | None = None, key_file: str | Path | None = None,
              zenoh_config: str | Path | None = None, seed: int | None = None,
              speed: float = 1.0, start_timeout: float = 120.0, timeout: float | None = None,
              mode: str | None = None, on_event: EventSink | None = None,
              on_begin: Callable[[Mission, WorldProcess], None] | None = None,
              serve: bool = False, on_console: Callable[[WorldConsole], None] | None = None
              ) -> WorldOutcome:
    """The world process: serve the world, watch the mission until it ends (or SIGTERM, or the
    wall-clock bound), return what happened. InputError on bad input.

    `on_begin(mission, world_process)`, when given, is called once the runtime runs (a
    console header). The world always answers consoles that join from other processes
    (`bnmrta.serve.live`); with `serve`, its own `WorldConsole` also keeps the view for a page
    in this process, handed to `on_console` once the runtime runs (to start a web server)."""
    mission = load_live_mission(mission_path)
    key = team_key(key_file)
    rt = LiveRuntime(mission_key(mission), WORLD_NODE, key, speed=speed,
                     transport=transport(listen, connect, zenoh_config, mode))
    wall_limit = timeout if timeout is not None else mission.world.time_limit / speed + 60.0
    wp = WorldProcess(mission, rt, seed=seed, on_event=on_event,
                      start_timeout=start_timeout, wall_limit=wall_limit)
    console = WorldConsole(wp, serve=serve)
    stop = threading.Event()
    on_signals(stop.set)
    try:
        rt.start()
        if on_begin is not None:
            on_begin(mission, wp)
        if on_console is not None:
            on_console(console)
        rt.call_soon(wp.begin)
        rt.call_soon(console.begin)
        deadline = time.monotonic() + start_timeout + wall_limit + 30.0
        while not wp.done.wait(0.2):
            if stop.is_set():
                rt.call_soon(lambda: wp.end("terminated"))
                stop.clear()
            if time.monotonic() > deadline:
                log.error("world: the mission did not end in time; closing")
                break
        rt.close(timeout=3.0)  # the loop stops first: the monitor is ours to read now
        console.final()
        return wp.outcome()
    finally:
        rt.close(timeout=3.0)
