"""The decision-making agency's planning and assistant agents (Sec. 7.2).

`PlanningAgent` carries out the task the robot holds (drive, look, carry), `CoordinationAgent`
synchronises the members of a multi-robot task, `SuccessRateAgent` computes the robot's bids
from its own KB, `DrivingCPTAgent` keeps the driving skill's table current, and
`ReallocationAgent` decides when the robot needs a new MRTA process. The auctioneer side
(`task_allocation`, `auctioneer_selection`) is in `bnmrta.agents.mrta`.
"""

from __future__ import annotations

import contextlib
import json
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bnmrta.agents.evidence import attempt_evidence, given_c
from bnmrta.agents.framework import AgencyKind, Agent
from bnmrta.agents.information import send_via_exchange
from bnmrta.agents.knowledge import known_grid, own_rates, task_cost
from bnmrta.core.domain import RATE_MODELS, Point, Task
from bnmrta.core.inference import RateMemo
from bnmrta.core.tables import battery_bin_of, cost_bin_of
from bnmrta.kb import FINAL_STATUSES
from bnmrta.runtime.base import Message, Performative
from bnmrta.topics import BID, COOP
from bnmrta.world.grid import Grid, PlanningError
from bnmrta.world.travel import GridCache, corners, cost_below, same_cost

IntArray = NDArray[np.intp]


def grids(agent: Agent) -> GridCache:
    g = agent.ctx.shared.get("grids")
    if not isinstance(g, GridCache):
        g = GridCache(agent.settings.mission)
        agent.ctx.shared["grids"] = g
    return g


#: how many of a robot's latest known maps `known_map` remembers
SEEN_GRIDS = 8


def known_map(agent: Agent) -> Grid:
    """The grid of the map the robot's KB knows now (`knowledge.known_grid`), remembered
    among the robot's last few (`SEEN_GRIDS`): a map change looks there for an earlier map
    whose held task's field was searched already (`ReallocationAgent._map`)."""
    grid = known_grid(agent.kb, grids(agent))
    seen: list[Grid] = agent.ctx.shared.setdefault("known_grids", [])
    if not seen or seen[-1] is not grid:
        seen[:] = [g for g in seen if g is not grid][-(SEEN_GRIDS - 1):]
        seen.append(grid)
    return grid


def rate_memo(agent: Agent) -> RateMemo:
    """The robot's remembered rates (`core.inference.RateMemo`) of the mission's table set."""
    m = agent.ctx.shared.get("rate_memo")
    if not isinstance(m, RateMemo) or m.tables is not agent.settings.tables:
        m = agent.ctx.shared["rate_memo"] = RateMemo(agent.settings.tables)
    return m


def success_memo(agent: Agent) -> RateMemo:
    """The robot's remembered P(H=Yes | C=Yes, evidence) (`evidence.p_success`) of the
    mission's table set: what each attempt's record keeps."""
    sure = given_c(agent.settings.tables)
    m = agent.ctx.shared.get("success_memo")
    if not isinstance(m, RateMemo) or m.tables is not sure:
        m = agent.ctx.shared["success_memo"] = RateMemo(sure)
    return m


def trigger(agent: Agent, reason: str, **data: Any) -> None:
    """Ask for an MRTA process because of something this robot saw (it originates it)."""
    agent.local("mrta/trigger", {"reason": reason, "originated": True, **data}, to="selection")


class PlanningAgent(Agent):
    """Executes the held task: path on the robot's own map, then the task's action."""

    name = "planning"
    agency = AgencyKind.DECISION
    thesis_names = ("planning",)
    crucial = True

    def setup(self) -> None:
        self.executing: str | None = None
        self.phase = "idle"
        self.goal = ""
        self.path: list[Point] = []
        self._cells = path_cells([])
        self.replans = 0
        self.found: bool | None = None
        self.attempt: dict[str, Any] | None = None
        self.rejoining: str | None = None
        self._n = 0
        for topic, h in (("award", self._award), ("execute", self._execute),
                         ("drive/done", self._drive_done), ("drive/reset", self._reset),
                         ("plan/go", self._go), ("target/result", self._target),
                         ("arm/done", self._arm_done), ("coop/complete", self._coop_complete),
                         ("tasks/completed", self._completed_elsewhere),
                         ("tasks/abandon", self._abandon),
                         ("map/changed", self._map_changed),
                         ("claim/granted", self._claim_granted), ("claim/lost", self._let_go),
                         ("claim/yield", self._let_go)):
            self.on_local(topic, h)
        if self.kb.get_meta("restarted"):
            self._give_back_after_restart()
            return
        # a backup that takes over resumes the task the KB says this robot is executing
        resume = self.kb.get_meta("executing")
        if resume:
            self.attempt = self.kb.get_meta("attempt")
            self.after(0.0, lambda: self._begin(str(resume), resumed=True))

    def _give_back_after_restart(self) -> None:
        """A restarted robot process does not resume the task its KB says it was executing:
        while it was down, its team may have given that task to another robot, which would
        then do it a second time. It gives the task back (no attempt recorded: its computer
        died, not the attempt) and asks for an MRTA process, which awards it again if it is
        still the best robot for it. A backup agent taking over inside a running process
        resumes instead (below): its knowledge base is current."""
        self.kb.set_meta("restarted", None)
        held = self.kb.get_meta("executing") or self.kb.robot_record(self.robot_id).task
        self._clear()
        self.kb.update_robot(self.robot_id, task=None, set_task=True)
        if held:
            self.emit("task_abandoned", task=held, reason="restarted")
        self.after(0.0, lambda: trigger(self, "restarted", task=held))

    @property
    def task(self) -> Task | None:
        return self.kb.task(self.executing) if self.executing else None

    # ------------------------------------------------------------------ awards
    def _award(self, msg: Message) -> None:
        tid = msg.content.get("task")
        if tid == self.executing:
            return
        if self.phase == "carry" and self.executing is not None:
            # carrying the target: stopping now would drop it where nobody can do the task;
            # the robot finishes (the exchange acknowledged the award as still holding it)
            self.emit("reassignment_refused", task=self.executing, reason="carrying")
            trigger(self, "still carrying", task=self.executing)
            return
        if self.executing is not None:
            self._abort("reassigned")

    def _execute(self, msg: Message) -> None:
        """Begin the awarded task once per award: a retried or replayed execute signal of a
        process already begun (the task may be done by now) changes nothing."""
        award = self.kb.get_meta("award") or {}
        pid = msg.content.get("process")
        if award.get("process") != pid or self.kb.get_meta("executed") == pid \
                or self.phase == "carry":
            return
        tid = award.get("task")
        go = msg.content.get("tasks")
        if go is not None and tid not in go:
            return      # held back: its old holder has not let it go yet
        self.kb.set_meta("executed", pid)
        if tid and tid != self.executing and not self._rejoin(str(tid)):
            if msg.content.get("unanimous", True):
                self._begin(str(tid))       # every robot follows this award: nobody else has it
            else:
                self.local("claim/request", {"task": tid, "process": pid,
                                             "key": self.kb.get_meta("award_key")},
                           to="claims")

    def _rejoin(self, tid: str) -> bool:
        """Awarded again a multi-robot task whose part this robot has done, still waiting
        for its declaration (a team mate missed the last arrival and the task moved): if it
        is still at the task's point it rejoins the new team there, without a new attempt
        (True); elsewhere it does the task again, a new part (False)."""
        done = list(self.kb.get_meta("parts_done") or [])
        if tid not in done:
            return False
        award = self.kb.get_meta("award") or {}
        team = list(award.get("team") or [])
        here = self.kb.robot_record(self.robot_id).position
        if self.kb.task_record(tid).status == "completed":
            return True
        if len(team) > 1 and math.dist(here, self.kb.task(tid).target) <= 1.0:
            # the old declarer may have declared it meanwhile: claim first, whoever knows it
            # done objects (a rejoin is never unanimous)
            self.rejoining = tid
            self.local("claim/request", {"task": tid, "process": award.get("process"),
                                         "key": self.kb.get_meta("award_key")}, to="claims")
            return True
        self.kb.set_meta("parts_done", [t for t in done if t != tid])
        return False

    def _rejoined(self, tid: str, team: list[str]) -> None:
        self.rejoining = None
        self.executing, self.phase = tid, "wait_team"
        self.kb.set_meta("executing", tid)
        self.local("coop/arrived", {"task": tid, "team": team}, to="coordination")

    def _claim_granted(self, msg: Message) -> None:
        """No objection: begin, if the award held now still gives this robot the task (a
        later process may have given it again, and this robot's bid missing from it, sent it
        no execute signal of its own)."""
        award = self.kb.get_meta("award") or {}
        tid = msg.content.get("task")
        if award.get("task") == tid and self.executing is None:
            if self.rejoining == tid:
                self._rejoined(str(tid), list(award.get("team") or []))
            else:
                self._begin(str(tid))

    def _let_go(self, msg: Message) -> None:
        """Another robot holds the task under a better award (`claim/lost`), or claims it under
        a later one (`claim/yield`): this robot does not do it, and says it is free."""
        tid = str(msg.content["task"])
        award = self.kb.get_meta("award") or {}
        if self.rejoining == tid:
            self.rejoining = None
        if award.get("task") != tid:
            return
        if self.executing == tid:
            self._abort(f"held by {msg.content.get('by')} under another award")
        self.kb.set_meta("award", {**award, "task": None, "team": []})
        self.kb.update_robot(self.robot_id, task=None, set_task=True)
        trigger(self, "task held by another robot", task=tid)

    def _begin(self, tid: str, resumed: bool = False) -> None:
        rec = self.kb.robot_record(self.robot_id)
        if rec.failed or rec.out_of_service:
            return
        if self.kb.task_record(tid).status in FINAL_STATUSES:
            return
        self.executing = tid
        self.replans = 0
        self.found = None
        self.kb.set_meta("executing", tid)
        if not resumed or self.attempt is None:
            task = self.kb.task(tid)
            robot = self.kb.robot(self.robot_id)
            d = task_cost(self.settings.mission, known_map(self), robot, task)
            self.attempt = {"task": tid, "started": self.now(), "evidence": attempt_evidence(
                self.kb, robot, task, d, self.settings.tables, success_memo(self))}
            self.kb.set_meta("attempt", self.attempt)
            declare = getattr(self.ctx.hardware, "task_started", None)
            if callable(declare):   # the body hears which task the robot sets off on
                declare(tid, self.attempt["evidence"])
            self.emit("task_started", task=tid, cost=d if math.isfinite(d) else None)
        self._request_go()

    def _abandon(self, msg: Message) -> None:
        """A task cancelled, or this robot taken out of service: stop it."""
        if self.executing in msg.content.get("tasks", []):
            self._abort(str(msg.content.get("reason", "abandoned")))

    def _abort(self, why: str) -> None:
        tid = self.executing
        if tid is None:
            return
        if self.phase in ("to_target", "carry"):
            self.local("drive/stop", {}, to="drive")
        self.emit("task_abandoned", task=tid, reason=why)
        self._clear()

    def _clear(self) -> None:
        self.executing = None
        self.phase = "idle"
        self.goal = ""
        self.attempt = None
        self.kb.set_meta("executing", None)
        self.kb.set_meta("attempt", None)
        self.kb.set_meta("carrying", None)

    def _finish_attempt(self, success: bool, why: str) -> None:
        if self.attempt is not None and self.executing is not None:
            self.kb.store_attempt(self.robot_id, self.executing, float(self.attempt["started"]),
                                  self.now(), success, dict(self.attempt["evidence"]))
            if not success:
                self.emit("task_failed", task=self.executing, reason=why)

    # ------------------------------------------------------------------ driving
    def _request_go(self) -> None:
        """Fresh pose from run_linkbot first, then plan (`plan/go`)."""
        self._n += 1
        self.goal = f"{self.executing}:{self._n}"
        self.local("state", {"topic": "plan/go", "to": "planning",
                             "payload": {"goal": self.goal}}, to="drive")

    def _go(self, msg: Message) -> None:
        task = self.task
        if task is None or msg.content.get("goal") != self.goal:
            return
        rec = self.kb.robot_record(self.robot_id)
        grid = known_map(self)
        try:
            self.path = plan_path(grid, rec.position, task.target)
            self._cells = path_cells(self.path, grid)
        except PlanningError as e:
            self._fail(f"no path: {e}")
            return
        self.phase = "to_target"
        self.local("drive", {"waypoints": [list(p) for p in self.path], "goal": self.goal,
                             "reply": "planning"}, to="drive")

    def _reset(self, msg: Message) -> None:
        if self.executing is not None and self.phase in ("to_target",):
            self._request_go()

    def _map_changed(self, msg: Message) -> None:
        if self.phase != "to_target" or not self.path:
            return
        grid = known_map(self)
        if bool(grid.blocked[self._cells].any()):     # a point of the path is blocked now
            self._request_go()

    def _drive_done(self, msg: Message) -> None:
        if msg.content.get("goal") != self.goal or self.phase != "to_target":
            return
        if msg.content.get("ok"):
            self._arrived_at_target()
            return
        self.after(0.0, self._blocked)   # let the condition agent file a failure first

    def _blocked(self) -> None:
        if self.executing is None:
            return
        if self.kb.robot_record(self.robot_id).failed:
            self._fail("robot failed", trigger_mrta=False)
            return
        self.replans += 1
        if self.replans > self.settings.max_replans:
            self._fail("blocked")
            return
        rec = self.kb.robot_record(self.robot_id)
        if "sensor" not in rec.spec.skills:
            # no range sensor: the bump tells where something is, on the step it was taking
            boxes = bump_boxes(self.path, rec.position,
                               self.settings.mission.planning_map().resolution)
            if boxes:
                self.local("map/bump", {"boxes": boxes}, to="map_update")
        self.after(0.0, self._request_go)

    def _arrived_at_target(self) -> None:
        task = self.task
        assert task is not None
        if task.id in self.settings.detection_tasks() and "camera" in task.skills:
            self.phase = "detect"
            self.local("camera/detect", {"task": task.id, "point": list(task.target)},
                       to="camera")
        elif task.deliver_to is not None:
            self.phase = "carry"
            self.kb.set_meta("carrying", task.id)     # the exchange and claims see it
            self.local("arm/move", {"task": task.id, "src": list(task.target),
                                    "dst": list(task.deliver_to)}, to="arm")
        else:
            self._work_done()

    def _target(self, msg: Message) -> None:
        if self.phase == "detect" and msg.content.get("task") == self.executing:
            self.found = bool(msg.content.get("found"))
            self._work_done()

    def _arm_done(self, msg: Message) -> None:
        if self.phase != "carry" or msg.content.get("task") != self.executing:
            return
        if msg.content.get("ok"):
            self._work_done()
        elif self.kb.robot_record(self.robot_id).failed:
            self._fail("robot failed", trigger_mrta=False)
        else:
            self._fail("could not carry the target")

    def _work_done(self) -> None:
        task = self.task
        assert task is not None
        award = self.kb.get_meta("award") or {}
        team = list(award.get("team") or [self.robot_id])
        if task.is_multi and len(team) > 1:
            self.phase = "wait_team"
            self.local("coop/arrived", {"task": task.id, "team": team}, to="coordination")
            return
        self._complete(declare=True, team=team)

    def _coop_complete(self, msg: Message) -> None:
        if self.phase == "wait_team" and msg.content.get("task") == self.executing:
            self._complete(declare=bool(msg.content.get("declare")),
                           team=list(msg.content.get("team", [])))

    def _complete(self, declare: bool, team: list[str]) -> None:
        """This robot's part is done (and, as the team's declarer, the task). A part done
        before, rejoined for a new team (its declaration was still missing), is not counted
        again: one success attempt, one robot_done per part."""
        tid = self.executing
        assert tid is not None
        if self._part_done(tid):
            self._finish_attempt(True, "")
            self.emit("robot_done", task=tid, found=self.found)
        if declare:
            self.local("task/done", {"task": tid, "found": self.found, "team": team},
                       to="task_list")
        self.kb.update_robot(self.robot_id, task=None, set_task=True)
        self._clear()

    def _part_done(self, tid: str) -> bool:
        """Remember (in the KB, for a backup too) that this robot's part of `tid` is done;
        False when it was already."""
        done = list(self.kb.get_meta("parts_done") or [])
        if tid in done:
            return False
        self.kb.set_meta("parts_done", [*done, tid])
        return True

    def _completed_elsewhere(self, msg: Message) -> None:
        if self.executing in msg.content.get("tasks", []):
            if self.phase == "wait_team":
                if self._part_done(str(self.executing)):
                    self._finish_attempt(True, "")
                    self.emit("robot_done", task=self.executing, found=None)
                self._clear()
            else:
                self._abort("completed by another robot")

    def _fail(self, why: str, trigger_mrta: bool = True) -> None:
        """Give the task up. Unless the robot itself failed (its rates say so already), the
        pair is remembered: the robot does not bid on the task again until what it knows of
        the map or of itself changes (`withheld`), so it is not re-awarded a task it cannot
        reach over and over."""
        tid = self.executing
        if self.phase in ("to_target", "carry"):
            self.local("drive/stop", {}, to="drive")
        self._finish_attempt(False, why)
        self.kb.update_robot(self.robot_id, task=None, set_task=True)
        self._clear()
        if trigger_mrta:
            if tid is not None:
                failed = dict(self.kb.get_meta("failed_tasks") or {})
                failed[tid] = own_state(self)
                self.kb.set_meta("failed_tasks", failed)
            trigger(self, "task failure", task=tid)


def path_cells(path: list[Point], grid: Grid | None = None) -> tuple[IntArray, IntArray]:
    """The lattice cells of a path's points (`Grid.cell` of `grid`, whose bounds and
    resolution every grid of the robot's `GridCache` shares), as two index arrays. Why:
    whether a newly sensed obstacle blocks the path (`PlanningAgent._map_changed`, on every
    map change while driving) is then one look-up instead of a `Grid.is_free` per point."""
    if grid is None or not path:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    cells = [grid.cell(p) for p in path]
    return (np.array([c[0] for c in cells], dtype=np.intp),
            np.array([c[1] for c in cells], dtype=np.intp))


def plan_path(grid: Grid, start: Point, goal: Point) -> list[Point]:
    """A path from the robot's continuous position: from the lattice point nearest to it, or,
    when that one is blocked (a bump marked it), from the best free corner of the cell it
    stands in, as cost D measures (`world.travel.corners`). PlanningError when none leads
    there.

    >>> from bnmrta.core.domain import Box, MapSpec
    >>> g = Grid(MapSpec(bounds=((0, 0), (4, 4))))
    >>> _ = g.add_obstacles([Box(min=(1.8, 1.8), max=(2.2, 2.2))])    # blocks (2, 2)
    >>> plan_path(g, (1.6, 1.6), (0.0, 0.0))[0]          # (2, 2) is nearest, (1, 2) best free
    (1.0, 2.0)
    """
    try:
        return grid.path(start, goal)
    except PlanningError:
        ii, jj, step = corners(grid, [start])
        order = sorted(range(step.shape[1]), key=lambda k: float(step[0, k]))
        for k in order:
            if math.isfinite(float(step[0, k])):
                with contextlib.suppress(PlanningError):
                    return grid.path(grid.point((int(ii[0, k]), int(jj[0, k]))), goal)
        raise


def point_ahead(path: list[Point], position: Point) -> Point | None:
    """The next waypoint of `path` beyond `position`: the end of the step the robot was on
    (found on the path's segment nearest to it; the path starts where the robot set off)."""
    if len(path) < 2:
        return None
    k = min(range(len(path) - 1),
            key=lambda i: _segment_distance(position, path[i], path[i + 1]))
    return next((q for q in path[k + 1:] if math.dist(q, position) > 0.5), None)


def bump_boxes(path: list[Point], position: Point, resolution: float) -> list[list[list[float]]]:
    """What a robot without a range sensor marks on its map when it is stopped on `path`:
    the cell it was stepping into, or, on a diagonal step from a lattice point, the two cells
    beside the step instead (the planner takes a diagonal only when both are free, and what
    stopped it may be in either; the cell ahead may well be free, and it may be the task's
    point). Boxes as [[x0, y0], [x1, y1]], one cell each.

    >>> bump_boxes([(0.0, 0.0), (1.0, 0.0)], (0.0, 0.0), 1.0)
    [[[0.5, -0.5], [1.5, 0.5]]]
    >>> bump_boxes([(0.0, 0.0), (1.0, 1.0)], (0.0, 0.0), 1.0)
    [[[0.5, -0.5], [1.5, 0.5]], [[-0.5, 0.5], [0.5, 1.5]]]
    """
    ahead = point_ahead(path, position)
    if ahead is None:
        return []
    h = resolution / 2.0

    def cell(p: Point) -> list[list[float]]:
        return [[p[0] - h, p[1] - h], [p[0] + h, p[1] + h]]

    k = path.index(ahead)
    start = path[k - 1] if k > 0 else None
    if start is not None and math.dist(start, position) < h:
        dx, dy = ahead[0] - start[0], ahead[1] - start[1]
        if abs(abs(dx) - resolution) < 1e-9 and abs(abs(dy) - resolution) < 1e-9:
            return [cell((start[0] + dx, start[1])), cell((start[0], start[1] + dy))]
    return [cell(ahead)]


def _segment_distance(p: Point, a: Point, b: Point) -> float:
    ab = (b[0] - a[0], b[1] - a[1])
    n = ab[0] ** 2 + ab[1] ** 2
    f = 0.0 if n == 0.0 else max(0.0, min(1.0, ((p[0] - a[0]) * ab[0]
                                                 + (p[1] - a[1]) * ab[1]) / n))
    return math.dist(p, (a[0] + f * ab[0], a[1] + f * ab[1]))


def own_state(agent: Agent) -> list[Any]:
    """What a failed attempt depended on: the robot's known map, where it is, its failure
    flag and skill conditions (a JSON value, compared for equality)."""
    rec = agent.kb.robot_record(agent.robot_id)
    return [[list(k) for k in agent.kb.map_key()], [round(c, 3) for c in rec.position],
            rec.failed, sorted(rec.conditions.items())]


def withheld(agent: Agent, tids: list[str]) -> set[str]:
    """Tasks this robot gave up and would fail again: nothing it knows changed since."""
    failed: dict[str, Any] = agent.kb.get_meta("failed_tasks") or {}
    if not failed:
        return set()
    now = json.loads(json.dumps(own_state(agent)))
    return {t for t in tids if t in failed and failed[t] == now}


class CoordinationAgent(Agent):
    """Coordinates a cooperative task: the team is done when every member has arrived."""

    name = "coordination"
    agency = AgencyKind.DECISION
    thesis_names = ("coordination",)

    def setup(self) -> None:
        self.teams: dict[str, list[str]] = {}
        self.arrived: dict[str, set[str]] = {}
        self.waiting: str | None = None
        self.done: set[str] = set()
        self._resend: Any = None
        self.on_local("coop/team", self._team)
        self.on_local("coop/arrived", self._me_arrived)
        self.on(COOP, self._peer_arrived, [Performative.INFORM])

    def _team(self, msg: Message) -> None:
        tid = msg.content.get("task")
        if tid:
            self.teams[str(tid)] = list(msg.content.get("team", []))
            self._check(str(tid))

    def _me_arrived(self, msg: Message) -> None:
        tid = str(msg.content["task"])
        self.teams.setdefault(tid, list(msg.content.get("team", [])))
        self.arrived.setdefault(tid, set()).add(self.robot_id)
        self.waiting = tid
        self._broadcast()
        self.cancel_resend()
        self._resend = self.every(self.settings.coop_period, self._broadcast)
        self._check(tid)

    def cancel_resend(self) -> None:
        if self._resend is not None:
            self._resend.cancel()
            self._resend = None

    def _broadcast(self) -> None:
        tid = self.waiting
        if tid is None:
            return
        for r in self.teams.get(tid, []):
            if r != self.robot_id and r not in self.arrived.get(tid, set()):
                self.send(Performative.INFORM, COOP, {"task": tid, "robot": self.robot_id}, r)

    def _peer_arrived(self, msg: Message) -> None:
        """A member arrived. A finished member answers a waiting one so it can finish too; an
        answer is never answered (two finished members would otherwise answer each other
        forever, and every duplicated copy would start another such chain)."""
        tid = str(msg.content["task"])
        rid = str(msg.content["robot"])
        self.arrived.setdefault(tid, set()).add(rid)
        if tid in self.done and not msg.content.get("answer"):
            self.send(Performative.INFORM, COOP, {"task": tid, "robot": self.robot_id,
                                                  "answer": True}, rid)
        self._check(tid)

    def _check(self, tid: str) -> None:
        if self.waiting != tid:
            return
        team = self.teams.get(tid, [])
        if team and set(team) <= self.arrived.get(tid, set()):
            declarer = min(team, key=self.settings.rank)
            self.done.add(tid)
            self.waiting = None
            self.cancel_resend()
            self.local("coop/complete", {"task": tid, "declare": declarer == self.robot_id,
                                         "team": team}, to="planning")


def held_view(agent: Agent, tids: list[str]) -> dict[str, Any]:
    """Who holds the offered tasks as far as this robot knows, and from which award (its key):
    what a newly elected auctioneer, which may have missed that award, learns from the bids;
    and the task whose target this robot is carrying, if any (it keeps that one)."""
    offered = set(tids)
    held = {r: t for r, t in agent.kb.robot_tasks().items() if t in offered}
    return {"award_key": agent.kb.get_meta("award_key"), "held": held,
            "carrying": agent.kb.get_meta("carrying")}


class SuccessRateAgent(Agent):
    """Computes the robot's success rates from its own KB and submits them (the bidder)."""

    name = "success_rate"
    agency = AgencyKind.DECISION
    thesis_names = ("success_rate_calculation",)
    crucial = True

    def setup(self) -> None:
        self.on_local("bid/compute", self._compute)

    def _compute(self, msg: Message) -> None:
        cfp = msg.content["cfp"]
        mission = self.settings.mission
        tids = [str(t) for t in cfp["tasks"]]
        tasks = [self.kb.task(t) for t in tids]
        known_map(self)     # the grid own_rates prices on, remembered
        robot, rates, travel = own_rates(self.kb, self.robot_id, tasks, mission,
                                         self.settings.tables, grids(self), rate_memo(self))
        gave_up = withheld(self, tids)
        for j, t in enumerate(tids):
            if t in gave_up:
                rates[j] = 0.0      # it gave this task up and nothing has changed since
        with self.kb.transaction():     # one commit for what the bid files
            self.kb.store_rates(str(cfp["process"]), self.now(), self.robot_id, tids,
                                [float(x) for x in rates])
            self.kb.set_meta("bid_costs", {t: (float(c) if math.isfinite(c) else None)
                                           for t, c in zip(tids, travel, strict=True)})
        rec = self.kb.robot_record(self.robot_id)
        states = self.kb.task_states()
        statuses = {t: [states[t][0], states[t][1]] for t in tids if states[t][0] != "released"}
        bid = {"robot": self.robot_id, "tasks": tids, "rates": [float(x) for x in rates],
               "robot_state": robot.model_dump(mode="json"), "holding": rec.task,
               "statuses": statuses, **held_view(self, tids)}
        send_via_exchange(self, Performative.PROPOSE, BID,
                          {"process": cfp["process"], "bids": [bid]},
                          str(msg.content["reply_to"]))
        rnd = int(cfp["round"])
        wait = (float(cfp.get("window", self.settings.bid_timeout)) + self.settings.settle
                + self.settings.ack_timeout * (self.settings.award_retries + 2))
        self.after(wait, lambda: self._award_check(rnd))

    def _award_check(self, rnd: int) -> None:
        key = self.kb.get_meta("award_key")
        if (key is None or int(key[0]) < rnd) and int(self.kb.get_meta("round_seen", 0)) <= rnd:
            trigger(self, "no award received", round=rnd)


class DrivingCPTAgent(Agent):
    """Keeps the robot's driving-skill table (P(K=Good|J)) current in the KB."""

    name = "cpt_driving"
    agency = AgencyKind.DECISION
    thesis_names = ("CPT_driving_update",)

    def setup(self) -> None:
        self.on_local("condition/changed", self._changed)

    def _changed(self, msg: Message) -> None:
        failed = bool(msg.content.get("failed"))
        k = self.settings.tables.k_failed if failed else self.settings.tables.k_for("driving")
        cond = msg.content.get("conditions", {}).get("driving")
        good = float(k[0, 0]) if failed or cond is None else float(cond)
        self.kb.set_meta("cpt/driving", {"P(K=Good|J=Yes)": good, "failed": failed})
        self.local("cpt/updated", dict(msg.content), to="reallocation")


class ReallocationAgent(Agent):
    """Decides when this robot needs a new MRTA process (re_task_allocation)."""

    name = "reallocation"
    agency = AgencyKind.DECISION
    thesis_names = ("re_task_allocation",)

    def setup(self) -> None:
        #: what the last check's rate depended on, and that rate (`_held_rate`)
        self._last_check: tuple[tuple[object, ...], float] | None = None
        self.on_local("cpt/updated", self._cpt)
        self.on_local("map/changed", self._map)
        self.every(self.settings.recheck_period, self._recheck)

    def _held(self) -> Task | None:
        tid = self.kb.robot_record(self.robot_id).task
        return self.kb.task(tid) if tid else None

    def _cpt(self, msg: Message) -> None:
        if msg.content.get("failed") and not msg.content.get("was_failed"):
            self.emit("robot_failed_detected")
            trigger(self, "robot failure")
        else:
            self._recheck(reason="skill condition change")

    def _map(self, msg: Message) -> None:
        """A new obstacle: ask for a process when it pushes the held task's cost into a
        higher bin (the rate depends on the cost only through its bin, Table 6.4)."""
        task = self._held()
        if task is None:
            return
        new = {tuple(map(tuple, b)) for b in msg.content.get("boxes", [])}
        known = self.kb.obstacles()
        old = [b for b in known if (tuple(b.min), tuple(b.max)) not in new]
        robot = self.kb.robot(self.robot_id)
        mission = self.settings.mission
        cache = grids(self)
        was, is_ = cache.grid_of(old), known_map(self)
        priced = priced_before(self.ctx.shared.get("known_grids", []), was, task)
        if priced is not None and same_cost(priced, is_, robot.position, task):
            return      # the cost before and now are one: no bin to move into
        before = task_cost(mission, was, robot, task)
        if not math.isfinite(before) or (priced is not was
                                         and same_cost(was, is_, robot.position, task)):
            return      # no cost to push up, or its route is open: the same cost
        tables = self.settings.tables

        def bin_of(c: float) -> int:
            return cost_bin_of(c, tables.cost_bin_width, tables.n_cost_bins)
        # the least cost in a higher bin than before's (inf: before is in the last bin)
        edge = math.inf
        if bin_of(before) < tables.n_cost_bins - 1:
            edge = (bin_of(before) + 1) * tables.cost_bin_width
            while bin_of(edge) <= bin_of(before):
                edge = math.nextafter(edge, math.inf)
        now = cost_below(mission, is_, robot, task, edge)
        if now is None:     # in a higher bin (or cut off): the cost itself, for the record
            now = task_cost(mission, is_, robot, task)
        if not math.isfinite(now) or bin_of(now) > bin_of(before):
            trigger(self, "obstacle found (cost change)", task=task.id,
                    cost=now if math.isfinite(now) else None, was=before)

    def _recheck(self, reason: str = "success rate below threshold") -> None:
        task = self._held()
        if task is None:
            return
        rate = self._held_rate(task)
        if rate <= self.settings.threshold:
            trigger(self, reason if reason != "skill condition change"
                    else "success rate below threshold", task=task.id, rate=rate)

    def _held_rate(self, task: Task) -> float:
        """The robot's rate for the task it holds, computed again only when something it
        depends on changed since the last check: the task, the robot's spec, pose, battery
        bin, failure, conditions and service, the KB's map version (a shipped rate model is a
        function of these alone; a plug-in's is computed every time).

        The memo (`rate_memo`) answers most of what this cache misses: of a Chapter 9 run's 31
        checks this cache answers 1 and the memo 30; the checks cost about the same CPU with
        the cache as without it (docs/benchmarks.md, the decfast branch). The cost's field is
        searched whole, not only as far as the robot: the planner and the next bids need the
        whole field of the same map, and a bounded search first measured no faster."""
        rec = self.kb.robot_record(self.robot_id)
        mission, tables = self.settings.mission, self.settings.tables
        key = (task, rec.spec, rec.position, battery_bin_of(rec.battery, tables.battery_edges),
               rec.failed, rec.conditions, rec.out_of_service, self.kb.map_version)
        last = self._last_check
        if last is not None and last[0] == key and mission.rates in RATE_MODELS:
            return last[1]
        known_map(self)
        _, rates, _ = own_rates(self.kb, self.robot_id, [task], mission, tables, grids(self),
                                rate_memo(self))
        self._last_check = (key, float(rates[0]))
        return float(rates[0])


def priced_before(seen: list[Grid], was: Grid, task: Task) -> Grid | None:
    """A grid that blocks no point `was` does, on which the task's cost is priced already:
    `was` itself when its field to the target was searched, else the latest of `seen` (the
    robot's earlier maps, `known_map`) with the fields to the target and the delivery point
    searched; None without one.

    Why: a map change seldom finds a field of `was`, the map just before the change, that
    the planner or a bid searched; the map the robot planned on, a few obstacles earlier, has
    them (13 of search_rescue 4's 40 changes, docs/benchmarks.md, the decfast2 branch), and
    its route, still open, shows the cost unchanged without `was`'s search
    (`travel.same_cost`)."""
    try:
        if was.known_field(task.target) is not None:
            return was
        for g in reversed(seen):
            if g is was or g.known_field(task.target) is None or (
                    task.deliver_to is not None and g.known_field(task.deliver_to) is None):
                continue
            if not bool((g.blocked & ~was.blocked).any()):
                return g
    except PlanningError:       # a point off the map: the plain computation says what it costs
        return None
    return None


__all__ = ["CoordinationAgent", "DrivingCPTAgent", "PlanningAgent",
           "ReallocationAgent", "SuccessRateAgent"]
