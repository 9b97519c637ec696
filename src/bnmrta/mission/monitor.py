"""The mission's observer: it collects what agents and the world report and knows when the
mission is over; and the invariants every run must keep.

The monitor only watches (Mesa's "observation kept apart"): no agent reads it. Its release
bookkeeping mirrors the task list agents' (`bnmrta.agents.information.release_ready`) from the
completions it hears of, so it can tell when every task that can still be released is done.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from bnmrta.core.domain import Mission
from bnmrta.runtime.base import Clock

if TYPE_CHECKING:
    from bnmrta.mission.result import MrtaProcess

_T = re.compile(r"t=(\d+(?:\.\d+)?)")

#: events that show the mission moving (a run with none for `stall_limit` seconds has stalled)
PROGRESS = frozenset({"allocation", "task_started", "robot_done", "task_completed", "takeover",
                      "auctioneer_elected", "task_failed"})

EventSink = Callable[[dict[str, Any]], None]


class Monitor:
    """Collects agents' and world events; knows when the mission is over."""

    def __init__(self, mission: Mission, clock: Clock, on_event: EventSink | None) -> None:
        self.mission = mission
        self.clock = clock
        self.events: list[dict[str, Any]] = []
        self.completed: dict[str, list[float]] = {}
        self.found: dict[str, bool | None] = {}
        self.released: dict[str, float] = {}
        self.on_event = on_event
        self.last_progress = 0.0
        self.done = False
        self._check_releases()

    def emit(self, kind: str, data: dict[str, Any]) -> None:
        """The agents' (and the world process's) event sink."""
        ev = {"kind": kind, **data}
        self.events.append(ev)
        if kind in PROGRESS:
            self.last_progress = self.clock.now()
        if kind == "task_completed":
            tid = str(data["task"])
            self.completed.setdefault(tid, []).append(float(data["t"]))
            if tid not in self.found or self.found[tid] is None:
                self.found[tid] = data.get("found")
            self._check_releases()
        if self.on_event is not None:
            self.on_event(ev)

    def tick_releases(self) -> None:
        """A release time came: release what is due."""
        self._check_releases()

    def schedule_releases(self) -> None:
        """Set a timer at every `t=SECONDS` release time of the mission."""
        for tp in time_points(self.mission):
            self.clock.call_later(tp - self.clock.now(), self.tick_releases)

    def releasable(self, tid: str, seen: frozenset[str] = frozenset()) -> bool:
        """Could the task still be released? False only once one of its conditions is known
        never to hold: it waits on a `found:` task that was completed without finding its
        target, or on a task that is itself ruled out. Waiting on itself (a release cycle: the
        loader refuses one, a mission built in code may have it) rules nothing out, so such a
        task is never counted as resolved and the mission does not end in success."""
        if tid in self.released or tid in seen:
            return True
        for c in self.mission.task(tid).release:
            kind, _, dep = c.partition(":")
            if kind == "found" and dep in self.completed and self.found.get(dep) is False:
                return False
            if dep and kind in ("found", "completed", "released") and not self.releasable(
                    dep, seen | {tid}):
                return False
        return True

    def _check_releases(self) -> None:
        now = self.clock.now()
        for t in self.mission.tasks:
            if t.id in self.released:
                continue
            if self._ready(t.release, now):
                self.released[t.id] = now
                ev = {"kind": "task_released", "t": now, "task": t.id}
                self.events.append(ev)
                if self.on_event is not None:
                    self.on_event(ev)
        self.done = all(self._resolved(t.id) for t in self.mission.tasks)

    def _ready(self, conds: tuple[str, ...], now: float) -> bool:
        for c in conds:
            if c == "start":
                continue
            m = _T.fullmatch(c)
            if m:
                if now + 1e-9 < float(m.group(1)):
                    return False
                continue
            kind, _, tid = c.partition(":")
            if kind == "found" and not (tid in self.completed and self.found.get(tid)):
                return False
            if kind == "completed" and tid not in self.completed:
                return False
            if kind == "released" and tid not in self.released:
                return False
        return True

    def _resolved(self, tid: str) -> bool:
        """Done with: completed, or never to be released because a condition failed."""
        return tid in self.completed or not self.releasable(tid)


def time_points(mission: Mission) -> list[float]:
    """The mission's `t=SECONDS` release times, sorted."""
    out = []
    for t in mission.tasks:
        for c in t.release:
            m = _T.fullmatch(c)
            if m:
                out.append(float(m.group(1)))
    return sorted(set(out))


def check_invariants(mission: Mission, processes: Sequence[MrtaProcess],
                     completed: dict[str, list[float]],
                     events: Sequence[dict[str, Any]] = ()) -> list[str]:
    """No robot on two tasks, no task over its team size (in every allocation and in what the
    robots actually executed, at every instant), no task completed twice."""
    return (_allocation_violations(mission, processes) + _execution_violations(mission, events)
            + [f"task {t} completed {len(times)} times"
               for t, times in completed.items() if len(times) > 1])


def _allocation_violations(mission: Mission, processes: Sequence[MrtaProcess]) -> list[str]:
    out = []
    for p in processes:
        seen: dict[str, str] = {}
        for t, rs in p.assignments.items():
            size = mission.task(t).robots.count
            if size is not None and len(rs) > size:
                out.append(f"process {p.process}: task {t} has {len(rs)} robots, needs {size}")
            for r in rs:
                if r in seen:
                    out.append(f"process {p.process}: robot {r} on {seen[r]} and {t}")
                seen[r] = t
    return out


def _execution_violations(mission: Mission, events: Sequence[dict[str, Any]]) -> list[str]:
    out = []
    doing: dict[str, str] = {}
    for e in events:
        rid, kind = e.get("robot"), e["kind"]
        if not isinstance(rid, str):
            continue
        if kind == "task_started":
            tid = str(e["task"])
            if rid in doing:
                out.append(f"t={e['t']:.2f}: {rid} starts {tid} while on {doing[rid]}")
            doing[rid] = tid
            on = sum(1 for x in doing.values() if x == tid)
            size = mission.task(tid).robots.count
            if size is not None and on > size:
                out.append(f"t={e['t']:.2f}: {on} robots execute {tid}, its team is {size}")
        elif kind in ("robot_done", "task_abandoned", "task_failed", "node_crashed"):
            doing.pop(rid, None)
    return out
