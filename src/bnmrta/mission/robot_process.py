"""One robot of a live mission as its own process: its agents on a `LiveRuntime`.

The node is the simulator's, assembled by the same `assemble_robot`; its body is a
`RemoteHardware` served by the world process (or any `Hardware` a factory makes). A robot whose
knowledge base already belongs to this mission rejoins from it (the restart case) instead of
starting afresh. `run_robot` is the whole process: up, wait for the start, run, report, leave.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from bnmrta.agents.settings import Settings
from bnmrta.core.domain import Mission, Robot
from bnmrta.errors import InputError
from bnmrta.io.tables_file import mission_tables
from bnmrta.mission.node import assemble_robot
from bnmrta.mission.protocol import CONTROL, MONITOR, mission_key, plain, robot_control
from bnmrta.mission.session import load_live_mission, on_signals, team_key, transport
from bnmrta.runtime.base import Message, Performative, TimerHandle, node_of
from bnmrta.runtime.live import LiveRuntime
from bnmrta.topics import CRASH, END, EVENTS, LIVELINESS, READY, REPORT, START, WORLD_NODE
from bnmrta.world.hardware import Hardware
from bnmrta.world.remote import RemoteHardware
from bnmrta.world.travel import GridCache

log = logging.getLogger("bnmrta.live")

#: events sent in one frame at most (a frame stays far below `runtime.wire.MAX_FRAME`)
EVENTS_PER_FRAME = 32

HardwareFactory = Callable[[LiveRuntime, Robot], Hardware]
"""Makes a robot's `Hardware` (default: `RemoteHardware`, served by the world process)."""


class RobotProcess:
    """One robot's agents on a live runtime, started when the world says so."""

    def __init__(self, mission: Mission, robot_id: str, rt: LiveRuntime, kb_path: Path,
                 world_timeout: float = 15.0, fresh: bool = False,
                 hardware: HardwareFactory | None = None) -> None:
        self.mission, self.robot_id, self.rt = mission, robot_id, rt
        self.me = robot_control(robot_id)
        self.world_timeout = world_timeout
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
            self.settings = Settings.from_mission(mission, mission_tables(mission))
        self.team = {r.id for r in mission.robots} - {robot_id}
        robot = mission.robot(robot_id)
        self.hw = (hardware(rt, robot) if hardware is not None
                   else RemoteHardware(rt, robot, WORLD_NODE))
        grids = GridCache(mission, one_robot=True)
        assembled = assemble_robot(mission, robot_id, rt, self.hw, self._emit, kb_path=kb_path,
                                   settings=self.settings, grids=grids, fresh=fresh)
        self.kb, self.node, self.rejoined = assembled.kb, assembled.node, assembled.rejoined
        grids.warm(self.kb.obstacles(), mission.tasks)   # path searches now, not in the bids
        self.started = threading.Event()
        self.finished = threading.Event()
        self.exit_code = 1
        self.reason = ""
        self._world_lost: TimerHandle | None = None
        self._ready_timer: TimerHandle | None = None
        self.ending = False
        self._sees: set[str] = set()
        self.events_sent = 0
        self._outbox: list[dict[str, Any]] = []
        self._outbox_lock = threading.RLock()   # re-entered: the flush's own publish asks
        rt.before_send = self._flush
        rt.subscribe(self.me, START, self._on_start)
        rt.subscribe(self.me, END, self._on_end)
        rt.subscribe(self.me, CRASH, self._on_crash)
        rt.subscribe(self.me, LIVELINESS, self._on_presence)

    def _emit(self, kind: str, data: dict[str, Any]) -> None:
        """The agents' event sink: every event goes to the world's monitor, those of one turn
        of the loop (a handler's, and any queued meanwhile) in one frame (`_flush`), sent
        before any other frame this process sends after them (`LiveRuntime.before_send`):
        the monitor checks what robots do in the order their events arrive (a new holder's
        start after its old holder's abandoning the task).

        Why: taking an operator's request in files two events and acknowledges it, three
        signed frames per robot and request when each event went alone; with 50 robot
        processes on two cores, every frame is CPU the round of bids waits on."""
        self.events_sent += 1
        with self._outbox_lock:
            self._outbox.append(plain({"kind": kind, **data}))
            n = len(self._outbox)
        if n >= EVENTS_PER_FRAME:
            self._flush()
        elif n == 1:
            self.rt.call_soon(self._flush)

    def _flush(self) -> None:
        """Send the events not sent yet, in the order they happened (`{"events": [...]}`)."""
        with self._outbox_lock:
            if not self._outbox:
                return
            batch, self._outbox = self._outbox, []
            self.rt.publish(Message(Performative.INFORM, f"{self.robot_id}/events", EVENTS,
                                    {"events": batch}, receiver=MONITOR))

    def _on_presence(self, msg: Message) -> None:
        node, alive = str(msg.content["node"]), bool(msg.content["alive"])
        if alive:
            self._sees.add(node)
        else:
            self._sees.discard(node)
        if not alive and node in self.team and self.started.is_set() and not self.ending:
            self._mark_silent(node)
        if node == WORLD_NODE:
            self._world_presence(alive)
        if not self.started.is_set() and self._ready_timer is None:
            # one report per burst of arrivals (a team of 50 appears within milliseconds)
            self._ready_timer = self.rt.call_later(0.05 * self.rt.speed, self._report_ready)

    def _world_presence(self, alive: bool) -> None:
        if not alive and self.started.is_set() and not self.ending:
            log.warning("%s: the world's process is gone; waiting %g s for it",
                        self.robot_id, self.world_timeout)
            self._world_lost = self.rt.call_later(
                self.world_timeout * self.rt.speed,
                lambda: self._finish(1, "the world's process did not come back"))
        elif alive and self._world_lost is not None:
            self._world_lost.cancel()
            self._world_lost = None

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
        if self.started.is_set() or node_of(msg.sender) != WORLD_NODE:
            return
        self.started.set()
        self.rt.set_clock(float(msg.content["epoch"]), float(msg.content.get("speed", 1.0)))
        delay = max(0.0, -self.rt.now())
        log.info("%s: mission %s starts in %.2f s%s", self.robot_id, self.mission.name,
                 delay / self.rt.speed, " (rejoining from the knowledge base)"
                 if self.rejoined else "")
        self.rt.call_later(delay, self.node.start)

    def _on_crash(self, msg: Message) -> None:
        """A scripted crash fault: this computer dies now, as under kill -9 (no cleanup, no
        report; the knowledge base is what it was)."""
        if node_of(msg.sender) != WORLD_NODE or msg.content.get("robot") != self.robot_id:
            return
        log.warning("%s: crash fault: killing this process", self.robot_id)
        self._flush()       # what happened before the crash is sent, as without batching
        for h in logging.getLogger().handlers:
            h.flush()
        os.kill(os.getpid(), signal.SIGKILL)

    def _on_end(self, msg: Message) -> None:
        if node_of(msg.sender) != WORLD_NODE or self.ending:
            return
        self.ending = True
        if self.started.is_set():
            self.node.stop()
        self._flush()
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


def _wait(proc: RobotProcess, event: threading.Event, seconds: float) -> bool:
    """Wait for `event` up to `seconds`, returning early (False) when the process finished
    (a signal, a lost world): a robot waiting for its start still obeys SIGTERM."""
    deadline = time.monotonic() + seconds
    while not event.is_set():
        if proc.finished.is_set() or time.monotonic() >= deadline:
            return event.is_set()
        event.wait(min(0.2, max(0.0, deadline - time.monotonic())))
    return True


def run_robot(mission_path: str | Path, robot_id: str, *,
              connect: Sequence[str] | None = None, listen: Sequence[str] | None = None,
              kb: str | Path | None = None, key_file: str | Path | None = None,
              zenoh_config: str | Path | None = None, speed: float = 1.0,
              start_timeout: float = 120.0, timeout: float | None = None,
              fresh: bool = False, hardware: HardwareFactory | None = None,
              mode: str | None = None) -> int:
    """A robot process: 0 when the mission ended, 1 on a timeout, a signal or a lost world,
    InputError on bad input. `timeout` (wall seconds) bounds the whole run, the wait for the
    start included; by default the mission's time limit at `speed`, plus two minutes."""
    mission = load_live_mission(mission_path)
    if robot_id not in {r.id for r in mission.robots}:
        raise InputError("--id", None, f"no robot {robot_id!r} in mission {mission.name!r}")
    key = team_key(key_file)
    kb_path = Path(kb) if kb is not None else Path("kb") / f"{robot_id}.sqlite"
    rt = LiveRuntime(mission_key(mission), robot_id, key, speed=speed,
                     transport=transport(listen, connect, zenoh_config, mode))
    proc = RobotProcess(mission, robot_id, rt, kb_path, fresh=fresh, hardware=hardware)
    limit = timeout if timeout is not None else mission.world.time_limit / speed + 120.0
    wall0 = time.monotonic()
    on_signals(proc.terminate)
    try:
        rt.start()
        log.info("%s: up (%s); waiting for the world to start the mission", robot_id,
                 "rejoining" if proc.rejoined else "fresh knowledge base")
        if not _wait(proc, proc.started, min(start_timeout, limit)):
            if not proc.finished.is_set():
                log.error("%s: no mission start within %g s", robot_id,
                          min(start_timeout, limit))
            return 1
        if not _wait(proc, proc.finished, limit - (time.monotonic() - wall0)):
            log.error("%s: mission not over within %g s; leaving", robot_id, limit)
            return 1
        log.info("%s: %s", robot_id, proc.reason)
        return proc.exit_code
    finally:
        rt.close(timeout=3.0)
        proc.close()
