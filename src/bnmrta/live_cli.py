"""Live missions: every robot its own process, the world another, all over eclipse-zenoh.

- `robot_command`: `bnmrta robot --mission M --id R3 [--connect E] [--listen E] [--kb PATH]`
  runs one robot's agents (the simulator's, unchanged) on a `LiveRuntime`, its body being a
  `RemoteHardware` served by the world process. A robot whose knowledge base already belongs
  to this mission rejoins from it (the restart case) instead of starting afresh.
- `world_command`: `bnmrta world --mission M [--report DIR]` serves the simulated world
  (`HardwareServer`), watches the mission (the same monitor as `bnmrta run`), and writes the
  same report at the end.
- `router_command`: `bnmrta router [--listen E]` runs a zenoh router; processes started with
  `--mode client --connect E` talk through it instead of a peer mesh.
- `launch_command`: `bnmrta launch SCENARIO [--report DIR] [--topology mesh|router]` starts the
  world and every robot (and, for `router`, a router) as processes on loopback with a fresh
  team key, runs the mission, leaves no process behind.

The mission protocol on top of the agents' own messages (all signed, see `runtime.wire`):
robots report `mission/ready` (who they see) until the world, once every robot sees the whole
team, broadcasts `mission/start` with the mission epoch (mission time 0 a moment later, so all
start together, as in simulation); a robot process that (re)appears later is sent the start at
once and joins the running mission. Robots send their agents' events on `mission/events`. At the
end the world broadcasts `mission/end`; robots answer `mission/report` (their attempts for the
training records) and exit. Every wait is bounded.

`main` is a plain argparse entry (`python -m bnmrta.live_cli robot|world|router|launch ...`) so that
`launch` can start its children without depending on how the typer CLI is wired.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from bnmrta.core.domain import Mission, Robot
from bnmrta.errors import InputError
from bnmrta.runtime.base import Message, Performative, TimerHandle, node_of
from bnmrta.runtime.live import LiveRuntime, TransportConfig
from bnmrta.runtime.wire import KEY_ENV, LIVELINESS_TOPIC, WireError, generate_team_key
from bnmrta.runtime.wire import load_team_key as _load_key
from bnmrta.world.hardware import Hardware

log = logging.getLogger("bnmrta.live")

READY, START, END, EVENTS, REPORT = (
    "mission/ready", "mission/start", "mission/end", "mission/events", "mission/report")
WORLD = "world"
CONTROL = f"{WORLD}/control"
MONITOR = f"{WORLD}/monitor"

#: wall seconds between the start broadcast and mission time 0
START_LEAD = 0.5
#: the world prints an allocation's rate table up to this many bidders, else its assignments
WORLD_TABLE_ROWS = 12


# --- helpers ---------------------------------------------------------------------------------


def mission_key(mission: Mission) -> str:
    """The mission's name as a zenoh key chunk (`bnmrta/<key>/...`)."""
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", mission.name) or "mission"


def plain(obj: Any) -> Any:
    """A JSON value for `obj` (numpy scalars and arrays, tuples, sets, paths included)."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _load_mission(path: str | Path) -> Mission:
    from bnmrta.io.mission_file import load_mission

    p = Path(path)
    if not p.exists():
        raise InputError(str(p), None, "no such mission file")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        return load_mission(p)


def _team_key(key_file: str | Path | None) -> bytes:
    try:
        return _load_key(key_file)
    except WireError as e:
        raise InputError(str(key_file) if key_file else KEY_ENV, None, str(e)) from None


def _transport(listen: Sequence[str] | None, connect: Sequence[str] | None,
               zenoh_config: str | Path | None, mode: str | None = None) -> TransportConfig:
    if mode not in (None, "peer", "client"):
        raise InputError("--mode", None, f"{mode!r}: use peer or client")
    if mode == "client" and not connect and zenoh_config is None:
        raise InputError("--mode", None, "client needs --connect (the router's endpoint)")
    m = cast(Any, mode)
    return TransportConfig(listen=list(listen) if listen else None,
                           connect=list(connect) if connect else None,
                           zenoh_config=zenoh_config, mode=m)


HardwareFactory = Callable[[LiveRuntime, Robot], Hardware]
"""Makes a robot's `Hardware` (default: `RemoteHardware`, served by the world process)."""


def _on_signals(action: Callable[[], None]) -> None:
    """SIGTERM and SIGINT end the run cleanly (when called from the main thread)."""
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: action())


class MissionClock:
    """The runtime's clock held at 0 until the mission starts (its epoch in the future).

    The world is built before mission time 0 so that its hardware is served the moment the
    robots start; through this clock its trajectory and its faults are on mission time.
    """

    def __init__(self, rt: LiveRuntime) -> None:
        self.rt = rt

    def now(self) -> float:
        return max(0.0, self.rt.now())

    def call_later(self, delay: float, callback: Callable[[], None]) -> TimerHandle:
        return self.rt.call_later(delay + max(0.0, -self.rt.now()), callback)


# --- the robot process -----------------------------------------------------------------------


class RobotProcess:
    """One robot's agents on a live runtime, started when the world says so."""

    def __init__(self, mission: Mission, robot_id: str, rt: LiveRuntime, kb_path: Path,
                 world_timeout: float = 15.0, fresh: bool = False,
                 hardware: HardwareFactory | None = None) -> None:
        from bnmrta.agents.framework import RobotContext
        from bnmrta.agents.knowledge import GridCache
        from bnmrta.agents.settings import Settings
        from bnmrta.agents.setups import build_node, seed_kb
        from bnmrta.kb import KnowledgeBase
        from bnmrta.rates import mission_tables
        from bnmrta.world.remote import RemoteHardware

        self.mission, self.robot_id, self.rt = mission, robot_id, rt
        self.me = f"{robot_id}/control"
        self.world_timeout = world_timeout
        if fresh and kb_path.exists():
            for suffix in ("", "-wal", "-shm"):
                Path(str(kb_path) + suffix).unlink(missing_ok=True)
        rejoin = kb_path.exists()
        self.kb = KnowledgeBase(kb_path, robot_id)
        owner = self.kb.get_meta("mission")
        if rejoin and owner not in (None, mission.name):
            self.kb.close()
            raise InputError(str(kb_path), None,
                             f"knowledge base of mission {owner!r}, not {mission.name!r}")
        self.rejoined = rejoin and owner == mission.name
        if not self.rejoined:
            seed_kb(self.kb, mission, robot_id)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
            settings = Settings.from_mission(mission, mission_tables(mission))
        self.settings = settings
        self.team = {r.id for r in mission.robots} - {robot_id}
        robot = mission.robot(robot_id)
        self.hw = (hardware(rt, robot) if hardware is not None
                   else RemoteHardware(rt, robot, WORLD))
        grids = GridCache(mission)
        grids.warm(self.kb, mission.tasks)   # path searches now, not during the first bids
        ctx = RobotContext(robot_id, rt, self.kb, settings, self.hw, self._emit,
                           {"grids": grids})
        self.node = build_node(ctx)
        self.started = threading.Event()
        self.finished = threading.Event()
        self.exit_code = 1
        self.reason = ""
        self._world_lost: TimerHandle | None = None
        self._ready_timer: TimerHandle | None = None
        self.ending = False
        self._sees: set[str] = set()
        self.events_sent = 0
        rt.subscribe(self.me, START, self._on_start)
        rt.subscribe(self.me, END, self._on_end)
        rt.subscribe(self.me, LIVELINESS_TOPIC, self._on_presence)

    def _emit(self, kind: str, data: dict[str, Any]) -> None:
        """The agents' event sink: every event goes to the world's monitor."""
        self.events_sent += 1
        self.rt.publish(Message(Performative.INFORM, f"{self.robot_id}/events", EVENTS,
                                plain({"kind": kind, **data}), receiver=MONITOR))

    def _on_presence(self, msg: Message) -> None:
        node, alive = str(msg.content["node"]), bool(msg.content["alive"])
        if alive:
            self._sees.add(node)
        else:
            self._sees.discard(node)
        if not alive and node in self.team and self.started.is_set() and not self.ending:
            self._mark_silent(node)
        if node == WORLD:
            if not alive and self.started.is_set() and not self.ending:
                log.warning("%s: the world's process is gone; waiting %g s for it",
                            self.robot_id, self.world_timeout)
                self._world_lost = self.rt.call_later(
                    self.world_timeout * self.rt.speed,
                    lambda: self._finish(1, "the world's process did not come back"))
            elif alive and self._world_lost is not None:
                self._world_lost.cancel()
                self._world_lost = None
        if not self.started.is_set() and self._ready_timer is None:
            # one report per burst of arrivals (a team of 50 appears within milliseconds)
            self._ready_timer = self.rt.call_later(0.05 * self.rt.speed, self._report_ready)

    def _report_ready(self) -> None:
        self._ready_timer = None
        if not self.started.is_set():
            self.rt.publish(Message(Performative.INFORM, self.me, READY,
                                    {"sees": sorted(self._sees), "rejoined": self.rejoined},
                                    receiver=CONTROL))

    def _mark_silent(self, rid: str) -> None:
        """Zenoh liveliness says `rid`'s process is gone: record it as silent for longer than
        the liveness timeout, so the auctioneer re-offers its task at its next check instead
        of waiting out the timeout. A robot that comes back is seen again with its next pose."""
        t = self.rt.now() - self.settings.liveness_timeout - 0.01
        self.kb.update_robot(rid, seen_at=t)
        log.info("%s: %s's process is gone (liveliness); recorded as silent", self.robot_id, rid)

    def _on_start(self, msg: Message) -> None:
        if self.started.is_set() or node_of(msg.sender) != WORLD:
            return
        self.started.set()
        self.rt.set_clock(float(msg.content["epoch"]), float(msg.content.get("speed", 1.0)))
        delay = max(0.0, -self.rt.now())
        log.info("%s: mission %s starts in %.2f s%s", self.robot_id, self.mission.name,
                 delay / self.rt.speed, " (rejoining from the knowledge base)"
                 if self.rejoined else "")
        self.rt.call_later(delay, self.node.start)

    def _on_end(self, msg: Message) -> None:
        if node_of(msg.sender) != WORLD or self.ending:
            return
        self.ending = True
        if self.started.is_set():
            self.node.stop()
        self.rt.publish(Message(
            Performative.INFORM, self.me, REPORT,
            plain({"attempts": self.kb.attempts(), "published": self.rt.published,
                   "events": self.events_sent, "rejected": self.rt.verifier.rejected}),
            receiver=CONTROL))
        # give the report time to leave before the session closes
        self.rt.call_later(0.3 * self.rt.speed, lambda: self._finish(0, "mission ended"))

    def _finish(self, code: int, reason: str) -> None:
        if self.finished.is_set():
            return
        self.exit_code, self.reason = code, reason
        self.finished.set()
        self.rt.stop()

    def terminate(self) -> None:
        """SIGTERM: leave at once (the knowledge base is kept; a restart rejoins from it)."""
        self.exit_code, self.reason = 1, "terminated"
        self.finished.set()
        self.rt.stop()

    def close(self) -> None:
        self.kb.close()


def robot_command(mission_path: str | Path, robot_id: str, *,
                  connect: Sequence[str] | None = None, listen: Sequence[str] | None = None,
                  kb: str | Path | None = None, key_file: str | Path | None = None,
                  zenoh_config: str | Path | None = None, speed: float = 1.0,
                  start_timeout: float = 120.0, timeout: float | None = None,
                  fresh: bool = False, hardware: HardwareFactory | None = None,
                  mode: str | None = None) -> int:
    """`bnmrta robot`: 0 when the mission ended, 1 on a timeout or a lost world, InputError
    on bad input. `timeout` (wall seconds) bounds the whole run; by default the mission's
    time limit at `speed`, plus two minutes."""
    mission = _load_mission(mission_path)
    if robot_id not in {r.id for r in mission.robots}:
        raise InputError("--id", None, f"no robot {robot_id!r} in mission {mission.name!r}")
    key = _team_key(key_file)
    kb_path = Path(kb) if kb is not None else Path("kb") / f"{robot_id}.sqlite"
    rt = LiveRuntime(mission_key(mission), robot_id, key, speed=speed,
                     transport=_transport(listen, connect, zenoh_config, mode))
    proc = RobotProcess(mission, robot_id, rt, kb_path, fresh=fresh, hardware=hardware)
    limit = timeout if timeout is not None else mission.world.time_limit / speed + 120.0
    _on_signals(lambda: proc.terminate())
    try:
        rt.start()
        log.info("%s: up (%s); waiting for the world to start the mission", robot_id,
                 "rejoining" if proc.rejoined else "fresh knowledge base")
        if not proc.started.wait(start_timeout) and not proc.finished.is_set():
            log.error("%s: no mission start within %g s", robot_id, start_timeout)
            return 1
        if not proc.finished.wait(limit):
            log.error("%s: mission not over within %g s; leaving", robot_id, limit)
            return 1
        log.info("%s: %s", robot_id, proc.reason)
        return proc.exit_code
    finally:
        rt.close(timeout=3.0)
        proc.close()


# --- the world process -----------------------------------------------------------------------


@dataclass
class WorldOutcome:
    """What the world process saw, beyond the report: for `launch`, tests and benchmarks."""

    result: Any  # bnmrta.mission_runner.MissionResult
    reports: dict[str, dict[str, Any]] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    started_at: float = 0.0
    joined: dict[str, list[float]] = field(default_factory=dict)
    crashed: dict[str, list[float]] = field(default_factory=dict)


class WorldProcess:
    """The simulated world served to robot processes, and the mission's monitor."""

    def __init__(self, mission: Mission, rt: LiveRuntime, *, seed: int | None = None,
                 on_event: Callable[[dict[str, Any]], None] | None = None,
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
        self.world: Any = None
        self.server: Any = None
        self.monitor: Any = None
        self._ending = False
        self._end_time = 0.0
        self._wall0 = time.monotonic()
        self._start_timer: TimerHandle | None = None
        rt.subscribe(CONTROL, READY, self._on_ready)
        rt.subscribe(CONTROL, REPORT, self._on_report)
        rt.subscribe(CONTROL, LIVELINESS_TOPIC, self._on_presence)
        rt.subscribe(MONITOR, EVENTS, self._on_event)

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
            team = set(self.robots) | {WORLD}
            if all(team <= self.ready.get(r, set()) for r in self.robots):
                self._start()

    def _start_anyway(self) -> None:
        if self.started:
            return
        if not self.alive:
            self._end(f"no robot joined within {self.start_timeout:g} s", final=True)
            return
        missing = sorted(set(self.robots) - self.alive)
        log.warning("world: starting without %s (not joined within %g s)",
                    ", ".join(missing), self.start_timeout)
        self._start()

    def _start(self) -> None:
        from bnmrta.mission_runner import Monitor, time_points
        from bnmrta.world.remote import HardwareServer
        from bnmrta.world.sim import World

        self.started = True
        if self._start_timer is not None:
            self._start_timer.cancel()
        epoch = time.time() + START_LEAD
        self.rt.set_clock(epoch)
        clock = MissionClock(self.rt)
        self.world = World(self.mission, clock, np.random.default_rng(self.seed))
        self.server = HardwareServer(self.rt, self.world)
        self.monitor = Monitor(self.mission, cast(Any, clock), self.on_event)
        for ev in self.extra_events:
            self.monitor.emit(ev["kind"], {k: v for k, v in ev.items() if k != "kind"})
        for tp in time_points(self.mission):
            clock.call_later(tp, self.monitor.tick_releases)
        for rid in self.robots:
            self.server.push(rid, force=True)
        self._send_start(None)
        self._wall0 = time.monotonic()
        clock.call_later(0.0, self._watch)
        log.info("world: mission %s starts (robots %s)", self.mission.name,
                 ", ".join(sorted(self.alive)))

    def _send_start(self, rid: str | None) -> None:
        self.rt.publish(Message(Performative.INFORM, CONTROL, START,
                                {"epoch": self.rt.epoch, "speed": self.rt.speed},
                                receiver=None if rid is None else f"{rid}/control"))

    # the mission

    def _on_event(self, msg: Message) -> None:
        if self.monitor is None or self._ending:
            return
        data = dict(msg.content)
        kind = str(data.pop("kind", "event"))
        self.monitor.emit(kind, data)

    def _watch(self) -> None:
        if self._ending:
            return
        m = self.monitor
        now = self.rt.now()
        if m.done:
            self._end("all tasks completed")
        elif now - m.last_progress > self.stall_limit:
            self._end("stalled")
        elif now >= self.mission.world.time_limit:
            self._end("time limit reached")
        elif self.wall_limit is not None and time.monotonic() - self._wall0 > self.wall_limit:
            self._end(f"wall-clock limit of {self.wall_limit:g} s reached")
        else:
            self.rt.call_later(0.5, self._watch)

    def _end(self, verdict: str, final: bool = False) -> None:
        if self._ending:
            return
        self._ending = True
        self.verdict = verdict
        self._end_time = max(0.0, self.rt.now())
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
        from bnmrta.mission_runner import MissionResult, check_invariants, process_from_event

        mission = self.mission
        m = self.monitor
        processes = ([process_from_event(e) for e in m.events if e["kind"] == "allocation"]
                     if m else [])
        world_events = [{"kind": e.kind, **e.as_dict()} for e in self.world.events] \
            if self.world is not None else []
        events = sorted((m.events if m else []) + world_events,
                        key=lambda e: float(e.get("t", 0.0)))
        completed = dict(m.completed) if m else {}
        violations = check_invariants(mission, processes, completed)
        done = bool(m and m.done)
        success = done and not violations
        verdict = ("all tasks completed" if success else
                   f"invariant violated: {violations[0]}" if violations else self.verdict)
        attempts = [a for r in self.reports.values() for a in r.get("attempts", [])]
        attempts.sort(key=lambda a: (a["started"], a["robot"]))
        traj = [(p.t, p.robot, p.x, p.y) for p in self.world.trajectory] \
            if self.world is not None else []
        sent = sum(int(r.get("published", 0)) for r in self.reports.values())
        rejected: dict[str, int] = dict(self.rt.verifier.rejected)
        for r in self.reports.values():
            for k, v in r.get("rejected", {}).items():
                rejected[k] = rejected.get(k, 0) + int(v)
        result = MissionResult(
            mission=mission, seed=self.seed, success=success, verdict=verdict,
            end_time=self._end_time, processes=processes, events=events,
            released=dict(m.released) if m else {}, completed=completed,
            found=dict(m.found) if m else {}, trajectory=traj, attempts=attempts,
            network={"sent": sent + self.rt.published, "delivered": self.rt.received,
                     "dropped": 0, "duplicated": 0, "local": 0,
                     "rejected": sum(rejected.values())},
            wall_seconds=time.monotonic() - self._wall0,
            events_run=len(events), violations=violations)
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
    path.write_text(json.dumps(plain(doc), indent=1) + "\n")


class DeferredPrinter:
    """Runs a console printer on its own thread, a moment after the events arrive.

    Why: rendering an allocation (a rich table) takes the world process milliseconds of CPU,
    and on one machine that CPU is taken from the robots right while they receive the award.
    Printing a fifth of a second later keeps the output in order and off the round trip."""

    def __init__(self, show: Callable[[dict[str, Any]], None], delay: float = 0.2) -> None:
        self._show, self._delay = show, delay
        self._items: list[dict[str, Any]] = []
        self._cond = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="bnmrta-printer", daemon=True)
        self._thread.start()

    def __call__(self, ev: dict[str, Any]) -> None:
        with self._cond:
            self._items.append(ev)
            self._cond.notify()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._items and not self._closed:
                    self._cond.wait()
                if not self._items and self._closed:
                    return
                closing = self._closed
            if not closing:
                time.sleep(self._delay)
            with self._cond:
                batch, self._items = self._items, []
            for ev in batch:
                try:
                    self._show(ev)
                except Exception:
                    log.exception("world: printing an event failed")

    def close(self, timeout: float = 5.0) -> None:
        """Print whatever is pending, then stop (bounded by `timeout`)."""
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout)


def world_command(mission_path: str | Path, *, listen: Sequence[str] | None = None,
                  connect: Sequence[str] | None = None, key_file: str | Path | None = None,
                  zenoh_config: str | Path | None = None, report: str | Path | None = None,
                  seed: int | None = None, speed: float = 1.0, start_timeout: float = 120.0,
                  timeout: float | None = None, quiet: bool = False,
                  mode: str | None = None) -> int:
    """`bnmrta world`: serve the world, watch the mission, write the report. 0 when the
    mission succeeded, 1 when it failed or timed out; InputError on bad input."""
    from rich.console import Console

    from bnmrta.report.cli import event_printer, store_records
    from bnmrta.report.files import write_report

    mission = _load_mission(mission_path)
    key = _team_key(key_file)
    out = Console(highlight=False, quiet=quiet)
    rt = LiveRuntime(mission_key(mission), WORLD, key, speed=speed,
                     transport=_transport(listen, connect, zenoh_config, mode))
    wall_limit = timeout if timeout is not None else mission.world.time_limit / speed + 60.0
    # no printer when quiet (rich would still render); big rate tables as assignments only
    printer = None if quiet else DeferredPrinter(
        event_printer(out, table_rows=WORLD_TABLE_ROWS))
    wp = WorldProcess(mission, rt, seed=seed, on_event=printer,
                      start_timeout=start_timeout, wall_limit=wall_limit)
    stop = threading.Event()
    _on_signals(stop.set)
    out.print(f"[bold]{mission.name}[/bold]: {len(mission.robots)} robots, "
              f"{len(mission.tasks)} tasks, {mission.system.kind} MRS, live "
              f"(speed {speed:g}); waiting for {', '.join(wp.robots)}")
    try:
        rt.start()
        rt.call_soon(wp.begin)
        deadline = time.monotonic() + start_timeout + wall_limit + 30.0
        while not wp.done.wait(0.2):
            if stop.is_set():
                rt.call_soon(lambda: wp._end("terminated"))
                stop.clear()
            if time.monotonic() > deadline:
                log.error("world: the mission did not end in time; closing")
                break
        rt.close(timeout=3.0)  # the loop stops first: the monitor is ours to read now
        outcome = wp.outcome()
    finally:
        rt.close(timeout=3.0)
        if printer is not None:
            printer.close()
    result = outcome.result
    verdict = "[bold green]mission succeeded[/]" if result.success else \
        "[bold red]mission failed[/]"
    out.print(f"{verdict}: {result.verdict} at {result.end_time:.2f} s "
              f"({len(result.processes)} MRTA processes, {result.wall_seconds:.2f} s wall)")
    if report is not None:
        rep = Path(report)
        files = write_report(result, rep)
        write_live_summary(outcome, rep / "live.json")
        n = store_records(result, rep)
        out.print(f"report: {files['summary']} ({n} training records in "
                  f"{rep / 'records.sqlite'})")
    return 0 if result.success else 1


# --- router ----------------------------------------------------------------------------------


def router_command(listen: Sequence[str] | None = None, *,
                   zenoh_config: str | Path | None = None, timeout: float | None = None) -> int:
    """`bnmrta router`: a zenoh router for processes started with `--mode client`.

    Why: a peer mesh of N processes keeps N(N-1)/2 links alive, each with its keep-alives; on
    one machine with dozens of processes that alone takes most of a core. Through a router each
    process keeps one link. The router only forwards frames: it needs no team key and cannot
    forge a message (they are signed), though it sees them (use TLS where that matters). It
    runs until SIGTERM/SIGINT or `timeout` wall seconds; the team does not survive its death.
    """
    import zenoh

    default = None if zenoh_config is not None else ["tcp/127.0.0.1:7447"]  # else the file's
    cfg = _transport(listen or default, None, zenoh_config, "peer").to_zenoh()
    cfg.insert_json5("mode", '"router"')
    stop = threading.Event()
    _on_signals(stop.set)
    session = zenoh.open(cfg)
    try:
        locators = json.loads(cfg.get_json("listen/endpoints"))
        print(f"router {session.info.zid()} listening on {', '.join(locators)}", flush=True)
        stop.wait(timeout)
    finally:
        with contextlib.suppress(Exception):
            session.close()  # type: ignore[no-untyped-call]  # the stub lacks "-> None"
    return 0


# --- launch ----------------------------------------------------------------------------------


def free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Team:
    """The processes of a launched mission; `close` leaves none behind."""

    world: subprocess.Popen[bytes]
    robots: dict[str, subprocess.Popen[bytes]]
    endpoint: str
    env: dict[str, str]
    kb_dir: Path
    logs: Path
    mission_path: Path
    speed: float
    extra: list[subprocess.Popen[bytes]] = field(default_factory=list)
    #: the zenoh router every process goes through (topology "router"), else None (a mesh)
    router: subprocess.Popen[bytes] | None = None

    def all(self) -> list[subprocess.Popen[bytes]]:
        return [self.world, *self.robots.values(), *self.extra,
                *([self.router] if self.router is not None else [])]

    @property
    def mode(self) -> str:
        """The zenoh mode of the team's processes: `client` through a router, else `peer`."""
        return "peer" if self.router is None else "client"

    def start_robot(self, rid: str) -> subprocess.Popen[bytes]:
        """(Re)start robot `rid` (a restart rejoins from its knowledge base)."""
        p = _spawn(["robot", str(self.mission_path), "--id", rid, "--connect", self.endpoint,
                    "--kb", str(self.kb_dir / f"{rid}.sqlite"), "--speed", str(self.speed),
                    "--mode", self.mode],
                   self.env, self.logs / f"{rid}.log")
        self.robots[rid] = p
        return p

    def kill9(self, rid: str) -> None:
        p = self.robots[rid]
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=10)

    def close(self, grace: float = 10.0) -> None:
        """Wait `grace` s for the processes to exit, then SIGTERM, then SIGKILL."""
        deadline = time.monotonic() + grace
        for p in self.all():
            if p is self.router:
                continue  # it never ends by itself: the signals below stop it
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
        for sig in (signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.all() if p.poll() is None]
            if not alive:
                break
            for p in alive:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, sig)
            for p in alive:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.wait(timeout=5.0)
        for p in self.all():  # whatever a child started in its group goes too
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGKILL)


def _spawn(args: list[str], env: dict[str, str], log_path: Path | None,
           stdout: int | None = None) -> subprocess.Popen[bytes]:
    out: Any = stdout
    if log_path is not None:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        out = open(log_path, "ab")  # noqa: SIM115 - handed to the child, closed below
    try:
        return subprocess.Popen([sys.executable, "-m", "bnmrta.live_cli", *args], env=env,
                                stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT if log_path is not None else None,
                                start_new_session=True)
    finally:
        if log_path is not None:
            out.close()


TOPOLOGIES = ("mesh", "router")


def _wait_listening(port: int, proc: subprocess.Popen[bytes], timeout: float) -> None:
    """Until something accepts TCP connections on the loopback `port` (the router `proc`)."""
    deadline = time.monotonic() + timeout
    while True:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            sock.settimeout(0.5)
            if sock.connect_ex(("127.0.0.1", port)) == 0:
                return
        if proc.poll() is not None:
            raise RuntimeError(f"the zenoh router exited with code {proc.returncode}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"the zenoh router did not listen on port {port} in {timeout:g} s")
        time.sleep(0.05)


def start_team(mission_path: str | Path, report: Path, *, speed: float = 1.0,
               timeout: float | None = None, world_log: Path | None = None,
               start_timeout: float = 120.0, topology: str = "mesh") -> Team:
    """Start the world and every robot on loopback with a fresh team key.

    `topology`: `mesh` (peer to peer: every process connects to the world's endpoint, zenoh
    completes the mesh) or `router` (a router process first; every process a client of it).
    """
    if topology not in TOPOLOGIES:
        raise InputError("--topology", None, f"{topology!r}: use mesh or router")
    mission = _load_mission(mission_path)
    port = free_loopback_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items() if k != KEY_ENV}
    env[KEY_ENV] = generate_team_key()  # in the environment: not visible in `ps`
    kb_dir = report / "kb"
    kb_dir.mkdir(parents=True, exist_ok=True)
    for r in mission.robots:
        for suffix in ("", "-wal", "-shm"):
            (kb_dir / f"{r.id}.sqlite{suffix}").unlink(missing_ok=True)
    logs = report / "logs"
    router = None
    try:
        if topology == "router":
            router = _spawn(["router", "--listen", endpoint], env, logs / "router.log")
            _wait_listening(port, router, timeout=30.0)  # a client's first connect must succeed
            wargs = ["world", str(mission_path), "--connect", endpoint, "--mode", "client"]
        else:
            wargs = ["world", str(mission_path), "--listen", endpoint]
        wargs += ["--report", str(report), "--speed", str(speed),
                  "--start-timeout", str(start_timeout)]
        if timeout is not None:
            wargs += ["--timeout", str(timeout)]
        world = _spawn(wargs, env, world_log)
    except BaseException:
        if router is not None:
            router.kill()
        raise
    team = Team(world=world, robots={}, endpoint=endpoint, env=env, kb_dir=kb_dir, logs=logs,
                mission_path=Path(mission_path), speed=speed, router=router)
    try:
        for r in mission.robots:
            team.start_robot(r.id)
    except BaseException:
        team.close(grace=0.0)
        raise
    return team


def launch_command(scenario: str | Path, report: str | Path | None = None, *,
                   speed: float = 1.0, timeout: float | None = None,
                   topology: str = "mesh") -> int:
    """`bnmrta launch`: the whole team as processes on loopback; the report as `bnmrta run`.
    0 when the mission succeeded, 1 otherwise; no process is left behind either way."""
    mission = _load_mission(scenario)
    tmp: tempfile.TemporaryDirectory[str] | None = None
    if report is None:
        tmp = tempfile.TemporaryDirectory(prefix="bnmrta-launch-")
        rep = Path(tmp.name)
    else:
        rep = Path(report)
        rep.mkdir(parents=True, exist_ok=True)
    wall = timeout if timeout is not None else mission.world.time_limit / speed + 60.0
    team = start_team(scenario, rep, speed=speed, timeout=wall, topology=topology)
    try:
        try:
            code = team.world.wait(timeout=wall + 180.0)
        except subprocess.TimeoutExpired:
            log.error("launch: the world process did not finish; stopping the team")
            code = 1
        return 0 if code == 0 else 1
    finally:
        team.close()
        if tmp is not None:
            shutil.rmtree(tmp.name, ignore_errors=True)
            tmp.cleanup()


# --- entry point for child processes ---------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m bnmrta.live_cli robot|world|launch ...` (what `launch` runs)."""
    p = argparse.ArgumentParser(prog="python -m bnmrta.live_cli")
    sub = p.add_subparsers(dest="cmd", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--connect", action="append")
    common.add_argument("--listen", action="append")
    common.add_argument("--key-file")
    common.add_argument("--zenoh-config")
    common.add_argument("--speed", type=float, default=1.0)
    common.add_argument("--timeout", type=float)
    common.add_argument("--start-timeout", type=float, default=120.0)
    common.add_argument("--mode", choices=["peer", "client"])
    r = sub.add_parser("robot", parents=[common])
    r.add_argument("mission")
    r.add_argument("--id", required=True)
    r.add_argument("--kb")
    r.add_argument("--fresh", action="store_true")
    w = sub.add_parser("world", parents=[common])
    w.add_argument("mission")
    w.add_argument("--report")
    w.add_argument("--seed", type=int)
    ro = sub.add_parser("router")
    ro.add_argument("--listen", action="append")
    ro.add_argument("--zenoh-config")
    ro.add_argument("--timeout", type=float)
    la = sub.add_parser("launch")
    la.add_argument("scenario")
    la.add_argument("--topology", choices=list(TOPOLOGIES), default="mesh")
    la.add_argument("--report")
    la.add_argument("--speed", type=float, default=1.0)
    la.add_argument("--timeout", type=float)
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        if a.cmd == "robot":
            return robot_command(a.mission, a.id, connect=a.connect, listen=a.listen, kb=a.kb,
                                 key_file=a.key_file, zenoh_config=a.zenoh_config,
                                 speed=a.speed, start_timeout=a.start_timeout,
                                 timeout=a.timeout, fresh=a.fresh, mode=a.mode)
        if a.cmd == "world":
            return world_command(a.mission, listen=a.listen, connect=a.connect,
                                 key_file=a.key_file, zenoh_config=a.zenoh_config,
                                 report=a.report, seed=a.seed, speed=a.speed,
                                 start_timeout=a.start_timeout, timeout=a.timeout,
                                 mode=a.mode)
        if a.cmd == "router":
            return router_command(a.listen, zenoh_config=a.zenoh_config, timeout=a.timeout)
        return launch_command(a.scenario, a.report, speed=a.speed, timeout=a.timeout,
                              topology=a.topology)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # zenoh's threads may linger; the session is closed already
