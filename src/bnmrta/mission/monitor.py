"""The mission's observer: it collects what agents and the world report and knows when the
mission is over; and the invariants every run must keep.

The monitor only watches (Mesa's "observation kept apart"): no agent reads it. Its release
bookkeeping mirrors the task list agents' (`bnmrta.agents.information.release_ready`) from the
completions it hears of, so it can tell when every task that can still be released is done.

Tasks change at run time (`bnmrta.mission.requests`): the monitor learns a task added from the
first `task_added` event an agent emits (a mission file's scheduled additions it expects from
the start, so a run does not end before they come), and counts a cancelled task
(`task_cancelled`) as resolved, as are the tasks that wait on one.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from bnmrta.core.domain import Mission, Task
from bnmrta.runtime.base import Clock

if TYPE_CHECKING:
    from bnmrta.mission.result import MrtaProcess

_T = re.compile(r"t=(\d+(?:\.\d+)?)")

#: events that show the mission moving (a run with none for `stall_limit` seconds has stalled)
PROGRESS = frozenset({"allocation", "task_started", "robot_done", "task_completed", "takeover",
                      "auctioneer_elected", "task_failed", "request_sent", "task_added",
                      "task_cancelled"})

EventSink = Callable[[dict[str, Any]], None]

#: mission seconds a scheduled request is given to reach the team (it is sent again until
#: acknowledged) before a run with nothing else left may end early
REQUEST_GRACE = 30.0


class Monitor:
    """Collects agents' and world events; knows when the mission is over."""

    def __init__(self, mission: Mission, clock: Clock, on_event: EventSink | None) -> None:
        self.mission = mission
        self.clock = clock
        self.events: list[dict[str, Any]] = []
        self.completed: dict[str, list[float]] = {}
        self.found: dict[str, bool | None] = {}
        self.released: dict[str, float] = {}
        #: every task the mission has or will have: its own, then those added at run time
        self.tasks: dict[str, Task] = {t.id: t for t in (*mission.tasks,
                                                         *mission.scheduled_tasks)}
        #: tasks added at run time that an agent reported (when the monitor first heard)
        self.added: dict[str, float] = {}
        self.cancelled: dict[str, float] = {}
        self._expected = {t.id for t in mission.scheduled_tasks}
        self.on_event = on_event
        self.last_progress = 0.0
        self.done = False
        #: tasks no team of the mission can ever staff (as the loader warns), and, once they
        #: are all that is left, those that keep the run from its end (`hopeless`)
        self.unstaffable = frozenset(mission.tasks[i].id for i, _ in mission.unstaffable_tasks())
        self.hopeless: list[str] = []
        self._requests_in_by = max((r.at or 0.0 for r in mission.requests),
                                   default=-REQUEST_GRACE) + REQUEST_GRACE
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
        elif kind == "task_added":
            self._task_added(data)
        elif kind == "task_cancelled" and str(data["task"]) not in self.cancelled:
            self.cancelled[str(data["task"])] = float(data["t"])
            self._check_releases()
        if self.on_event is not None:
            self.on_event(ev)

    def _task_added(self, data: dict[str, Any]) -> None:
        tid = str(data["task"])
        if tid in self.added:
            return
        self.added[tid] = float(data.get("t", self.clock.now()))
        if tid not in self.tasks:
            self.tasks[tid] = Task.model_validate(data["spec"])
        for tp in _task_time_points(self.tasks[tid]):
            if tp > self.clock.now():
                self.clock.call_later(tp - self.clock.now(), self.tick_releases)
        self._check_releases()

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
        if tid in self.released:
            return True
        if tid in self.cancelled:
            return False
        if tid in seen:
            return True    # a cycle: no condition on the way is known to fail
        task = self.tasks.get(tid)
        if task is None:
            return True    # named by a task added at run time, itself not heard of yet
        for c in task.release:
            kind, _, dep = c.partition(":")
            if kind == "found" and dep in self.completed and self.found.get(dep) is False:
                return False
            if dep in self.cancelled and dep not in self.completed and (
                    kind != "released" or dep not in self.released):
                return False
            if dep and kind in ("found", "completed", "released") and not self.releasable(
                    dep, seen | {tid}):
                return False
        return True

    def _check_releases(self) -> None:
        now = self.clock.now()
        for t in self.tasks.values():
            if t.id in self.released or t.id in self.cancelled or (
                    t.id in self._expected and t.id not in self.added):
                continue
            if self._ready(t.release, now):
                self.released[t.id] = now
                ev = {"kind": "task_released", "t": now, "task": t.id}
                self.events.append(ev)
                if self.on_event is not None:
                    self.on_event(ev)
        self.done = all(self._resolved(tid) for tid in self.tasks)
        self.hopeless = [] if self.done or not self.unstaffable else self._only_unstaffable_left()

    def _only_unstaffable_left(self) -> list[str]:
        """The never-staffable tasks, when every other task is done with or waits on one of
        them (nothing more will happen), else []."""
        stuck = set(self.unstaffable) - set(self.completed) - set(self.cancelled)
        grew = True
        while grew:
            grew = False
            for t in self.tasks.values():
                if t.id in stuck or t.id in self.released or self._resolved(t.id):
                    continue
                if any(c.partition(":")[2] in stuck for c in t.release
                       if c.partition(":")[0] in ("completed", "found")):
                    stuck.add(t.id)
                    grew = True
        if not stuck or not all(self._resolved(t) or t in stuck for t in self.tasks):
            return []
        return sorted(stuck & self.unstaffable)

    def nothing_more_can_happen(self) -> str | None:
        """The verdict to end a run with early when only never-staffable tasks (and what
        waits on them) are left and no scheduled request is still to come, else None. Only a
        simulated run without a viewer ends so: where an operator may still cancel such a task
        (a paced run, any live run, which a console may join), the stall limit ends it."""
        if not self.hopeless or self.clock.now() < self._requests_in_by:
            return None
        return f"stalled: {', '.join(self.hopeless)} can never be staffed"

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
        """Done with: completed, cancelled, or never to be released because a condition
        failed."""
        return tid in self.completed or tid in self.cancelled or not self.releasable(tid)


def time_points(mission: Mission) -> list[float]:
    """The mission's `t=SECONDS` release times, sorted."""
    return sorted({tp for t in mission.tasks for tp in _task_time_points(t)})


def _task_time_points(task: Task) -> list[float]:
    return [float(m.group(1)) for c in task.release if (m := _T.fullmatch(c))]


def check_invariants(mission: Mission, processes: Sequence[MrtaProcess],
                     completed: dict[str, list[float]],
                     events: Sequence[dict[str, Any]] = ()) -> list[str]:
    """No robot on two tasks, no task over its team size (in every allocation and in what the
    robots actually executed, at every instant), no task completed twice. Tasks added at run
    time are known from the agents' `task_added` events."""
    sizes = team_sizes(mission, events)
    return (_allocation_violations(sizes, processes) + _execution_violations(sizes, events)
            + [f"task {t} completed {len(times)} times"
               for t, times in completed.items() if len(times) > 1])


def team_sizes(mission: Mission, events: Sequence[dict[str, Any]]) -> dict[str, int | None]:
    """Each task's fixed team size (None for `all:SKILL`), those added at run time included."""
    out: dict[str, int | None] = {t.id: t.robots.count for t in mission.tasks}
    for e in events:
        if e["kind"] == "task_added" and str(e["task"]) not in out:
            out[str(e["task"])] = Task.model_validate(e["spec"]).robots.count
    return out


def _allocation_violations(sizes: dict[str, int | None],
                           processes: Sequence[MrtaProcess]) -> list[str]:
    out = []
    for p in processes:
        seen: dict[str, str] = {}
        for t, rs in p.assignments.items():
            size = sizes.get(t)
            if size is not None and len(rs) > size:
                out.append(f"process {p.process}: task {t} has {len(rs)} robots, needs {size}")
            for r in rs:
                if r in seen:
                    out.append(f"process {p.process}: robot {r} on {seen[r]} and {t}")
                seen[r] = t
    return out


def _execution_violations(sizes: dict[str, int | None],
                          events: Sequence[dict[str, Any]]) -> list[str]:
    """What the robots executed, in the order of the events' own times (stable: equal times
    keep the order they arrived in). A live team's events reach the monitor over several
    robots' links, so one robot's `task_abandoned` may arrive after the `task_started` of the
    robot that took the task over a moment later; arrival order would see two robots on it."""
    out = []
    doing: dict[str, str] = {}
    for e in sorted(events, key=lambda e: float(e.get("t", 0.0))):
        rid, kind = e.get("robot"), e["kind"]
        if not isinstance(rid, str):
            continue
        if kind == "task_started":
            tid = str(e["task"])
            if rid in doing:
                out.append(f"t={e['t']:.2f}: {rid} starts {tid} while on {doing[rid]}")
            doing[rid] = tid
            on = sum(1 for x in doing.values() if x == tid)
            size = sizes.get(tid)
            if size is not None and on > size:
                out.append(f"t={e['t']:.2f}: {on} robots execute {tid}, its team is {size}")
        elif kind in ("robot_done", "task_abandoned", "task_failed", "node_crashed"):
            doing.pop(rid, None)
    return out
