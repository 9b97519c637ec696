"""The information agency (Sec. 7.3): exchange, map update and fusion, target detection, task list.

`ExchangeAgent` is the robot's one door to the network: the thesis's many ``receive_*`` and
``send_*`` agents are its handlers (docs/agents.md has the mapping). It drops duplicated
messages (the network may repeat them), files what arrives in the KB and hands it to the agent
that acts on it over the local bus.

An operator's run-time requests (`bnmrta.mission.requests`) reach `RequestAgent`
(receive_operator_request), which takes each in once, acknowledges every copy and triggers an
MRTA process as a release does. The task list a robot sends (`task_list`) carries the spec of
every task added at run time and of every re-prioritised one, so a robot that missed the
operator learns them from its peers, and the `cancelled` status, which fusion never undoes.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from typing import Any

from pydantic import ValidationError

from bnmrta.agents.execution import boxes_from
from bnmrta.agents.framework import AgencyKind, Agent
from bnmrta.agents.leadership import current_leader
from bnmrta.agents.settings import release_conditions_of
from bnmrta.core.domain import (
    AddTask,
    CancelTask,
    Priority,
    Request,
    RobotIn,
    RobotOut,
    SetPriority,
    Task,
    request_problem,
    validate_request,
)
from bnmrta.kb import KnowledgeBase, status_advances
from bnmrta.runtime.base import Message, Performative, node_of
from bnmrta.topics import (
    ACK,
    AWARD,
    CFP,
    EXECUTE,
    MAP,
    NEED,
    OPERATOR_NODE,
    OPS_ACK,
    OPS_REQUEST,
    POSE,
    TASKS,
)


def award_key(content: dict[str, Any], rank: int) -> tuple[int, int]:
    """Later rounds win; in one round the better-ranked auctioneer wins."""
    return (int(content["round"]), -rank)


class ExchangeAgent(Agent):
    """Information exchange: every receive_* and send_* agent of Sec. 7.6 as one agent."""

    name = "exchange"
    agency = AgencyKind.INFORMATION
    thesis_names = ("receive_coop_robot_list", "receive_execute_task", "receive_map",
                    "receive_need_task_allocation", "receive_task", "receive_task_list",
                    "send_auctioneer_selection", "send_pose", "send_success_rate",
                    "(receive_operator_request: the network side)")
    crucial = True

    def setup(self) -> None:
        self._seen: deque[str] = deque(maxlen=512)
        self._seen_set: set[str] = set()
        for topic, h in ((CFP, self.receive_cfp), (AWARD, self.receive_task),
                         (EXECUTE, self.receive_execute_task), (MAP, self.receive_map),
                         (TASKS, self.receive_task_list), (POSE, self.receive_pose),
                         (NEED, self.receive_need_task_allocation),
                         (OPS_REQUEST, self.receive_request)):
            self.on(topic, self._dedup(h))
        self.on_local("send", self._send)
        self.every(self.settings.pose_period, self.send_pose, first=0.0)

    def _dedup(self, h: Any) -> Any:
        def wrapped(msg: Message) -> None:
            if msg.msg_id in self._seen_set:
                return
            if len(self._seen) == self._seen.maxlen:
                self._seen_set.discard(self._seen[0])
            self._seen.append(msg.msg_id)
            self._seen_set.add(msg.msg_id)
            h(msg)
        return wrapped

    def _note_round(self, content: dict[str, Any]) -> None:
        r = int(content.get("round", 0))
        if r > int(self.kb.get_meta("round_seen", 0)):
            self.kb.set_meta("round_seen", r)

    # ------------------------------------------------------------------ receive_*
    def receive_cfp(self, msg: Message) -> None:
        """An announcement: fuse its task list, then bid (fresh pose first, from run_linkbot)."""
        c = msg.content
        self._note_round(c)
        self.local("tasks/fuse", {"statuses": c.get("statuses", {})}, to="task_list")
        self.local("mrta/cfp_seen", {"process": c["process"], "auctioneer": c["auctioneer"],
                                     "round": c["round"]}, to="selection")
        reply = str(c.get("reply_to") or msg.sender)
        self.local("state", {"topic": "bid/compute", "to": "success_rate",
                             "payload": {"cfp": c, "reply_to": reply}}, to="drive")

    def receive_task(self, msg: Message) -> None:
        """An award (receive_task and receive_coop_robot_list): adopt it unless superseded.

        Every award that reaches this robot is first recorded as an observation
        (`award_received`, at handler entry, stale or not): when this robot knew the award, which
        the live benchmark compares with the announcement. The observation and the adoption are
        one commit (on a robot's file, every commit is a write to its journal); the agents are
        told and the auctioneer acknowledged once it is in."""
        c = msg.content
        reply = str(c.get("reply_to") or msg.sender)
        with self.kb.transaction():
            self.kb.store_observation(self.now(), "award_received", None,
                                      {"process": c["process"], "round": c["round"]})
            self._note_round(c)
            ack, adopted = self._adopt_award(c)
        if adopted is not None:
            mine, team = adopted
            self.local("award", {"process": c["process"], "task": mine, "team": team},
                       to="planning")
            self.local("coop/team", {"task": mine, "team": team, "process": c["process"]},
                       to="coordination")
        self.send(Performative.AGREE, ACK, ack, reply)

    def _adopt_award(self, c: dict[str, Any]) -> tuple[dict[str, Any], tuple[Any, list[Any]] |
                                                       None]:
        """The award into the KB unless superseded or adopted already: (the acknowledgement,
        (this robot's task, its team) if adopted now)."""
        key = award_key(c, self.settings.rank(str(c["auctioneer"])))
        held = self.kb.get_meta("award_key")
        ack: dict[str, Any] = {"process": c["process"], "robot": self.robot_id}
        if held is not None and tuple(held) > key:
            # superseded: say what this robot holds under the later award, so that auctioneer
            # does not start another team on it (two auctioneers for a while, under loss)
            return {**ack, "stale": True,
                    "holding": self.kb.robot_record(self.robot_id).task}, None
        if held is not None and tuple(held) == key:
            # a retried or replayed copy of the award already adopted: only acknowledge it
            # (adopting it again would restore a task this robot has finished since)
            return {**ack, "holding": self.kb.robot_record(self.robot_id).task}, None
        mine, team = None, []
        for tid, robots in c["assignments"].items():
            if self.robot_id in robots:
                mine, team = tid, list(robots)
        carrying = self.kb.get_meta("carrying")
        holding = carrying if carrying and carrying != mine else mine  # a carry is finished
        self.kb.set_meta_values({"award_key": list(key),
                                 "award": {"process": c["process"], "round": c["round"],
                                           "task": mine, "team": team}})
        # the whole allocation goes into the robot list: whoever is auctioneer next knows
        # who holds what, even for robots whose bids it will miss
        held = {r: t for t, rs in c["assignments"].items() for r in rs}
        self.kb.set_robot_tasks({**{str(rid): held.get(rid)
                                    for rid in set(c.get("bidders", [])) | set(held)},
                                 self.robot_id: holding})
        self.kb.set_holders(c["assignments"])
        # tasks of the award this robot knows are done: their new teams must not start them
        states = self.kb.task_states()
        done = {t: list(states[t]) for t in c["assignments"]
                if t in states and states[t][0] == "completed"}
        ack["holding"] = holding
        return ({**ack, "statuses": done} if done else ack), (mine, team)

    def receive_execute_task(self, msg: Message) -> None:
        c = msg.content
        reply = str(c.get("reply_to") or msg.sender)
        self.local("execute", {"process": c["process"], "tasks": c.get("tasks"),
                               "unanimous": c.get("unanimous", True)}, to="planning")
        self.send(Performative.AGREE, ACK, {"process": c["process"], "robot": self.robot_id,
                                            "execute": True}, reply)

    def receive_map(self, msg: Message) -> None:
        if msg.content.get("robot") == self.robot_id:
            return
        self.local("map/fuse", dict(msg.content), to="map_fusion")

    def receive_task_list(self, msg: Message) -> None:
        self.local("tasks/fuse", {"statuses": msg.content.get("statuses", {})}, to="task_list")

    def receive_request(self, msg: Message) -> None:
        """An operator's request, to the request agent (which answers every copy)."""
        self.local("request", {**msg.content, "sender": msg.sender}, to="requests")

    def receive_pose(self, msg: Message) -> None:
        """Robot list fusion at a coordinator: the sender's pose, state and held task."""
        c = msg.content
        rid = str(c["robot"])
        if rid == self.robot_id:
            return
        oos = c.get("out_of_service")
        try:
            self.kb.update_robot(rid, position=(float(c["pose"][0]), float(c["pose"][1])),
                                 battery=float(c["battery"]), failed=bool(c["failed"]),
                                 seen_at=self.now(), task=c.get("task"), set_task=True,
                                 out_of_service=None if oos is None else bool(oos))
        except KeyError:
            return

    def receive_need_task_allocation(self, msg: Message) -> None:
        """A robot asks for an MRTA process: what it knows of the tasks first (a release it
        saw may be why), then the request."""
        if msg.content.get("statuses"):
            self.local("tasks/fuse", {"statuses": msg.content["statuses"]}, to="task_list")
        self.local("mrta/need", dict(msg.content), to="selection")

    # ------------------------------------------------------------------ send_*
    def send_pose(self) -> None:
        """Tell the robots that coordinate this one where it is (send_pose)."""
        rec = self.kb.robot_record(self.robot_id)
        self.kb.update_robot(self.robot_id, seen_at=self.now())
        content = {"robot": self.robot_id, "pose": list(rec.position), "battery": rec.battery,
                   "failed": rec.failed, "task": rec.task,
                   "out_of_service": rec.out_of_service}
        to = {str(self.kb.get_meta("coordinator", "")), current_leader(self, self.robot_id)}
        for node in sorted(x for x in to if x and x != self.robot_id):
            self.send(Performative.INFORM, POSE, content, node)

    def _send(self, msg: Message) -> None:
        """send_success_rate, send_auctioneer_selection, and the map and task-list sends."""
        c = msg.content
        self.send(Performative(c["performative"]), str(c["topic"]), dict(c["content"]),
                  c.get("receiver"))


def send_via_exchange(agent: Agent, performative: Performative, topic: str,
                      content: dict[str, Any], receiver: str | None = None) -> None:
    """Hand a message to the robot's exchange agent for the network."""
    agent.local("send", {"performative": performative.value, "topic": topic,
                         "content": content, "receiver": receiver}, to="exchange")


class MapUpdateAgent(Agent):
    """Turns range scans (and bumps) into map updates, and shares them."""

    name = "map_update"
    agency = AgencyKind.INFORMATION
    thesis_names = ("map_update",)

    def setup(self) -> None:
        self.on_local("sensor/scan", self._scan)
        self.on_local("map/bump", self._scan)
        # boxes (as scanned) found inside an obstacle of the map: the map only grows, so such
        # a box stays known, and a robot scans the same parts tick after tick
        self._inside_known: set[tuple[float, float, float, float]] = set()
        self._known: tuple[int, list[tuple[float, float, float, float]]] = (-1, [])

    def _known_bounds(self) -> list[tuple[float, float, float, float]]:
        """The map's boxes grown by `_INSIDE_EPS`, made again when the map changed."""
        version, bounds = self._known
        if version != self.kb.map_version:
            eps = _INSIDE_EPS
            bounds = [(k.min[0] - eps, k.min[1] - eps, k.max[0] + eps, k.max[1] + eps)
                      for k in self.kb.obstacles()]
            self._known = (self.kb.map_version, bounds)
        return bounds

    def _scan(self, msg: Message) -> None:
        known = self._known_bounds()
        rest = []
        for b in msg.content["boxes"]:
            key = (float(b[0][0]), float(b[0][1]), float(b[1][0]), float(b[1][1]))
            if key in self._inside_known:
                continue
            x0, y0, x1, y1 = key
            if x0 < x1 and y0 < y1 and any(     # a box, inside one the map has
                    k0 <= x0 and k1 <= y0 and x1 <= k2 and y1 <= k3 for k0, k1, k2, k3 in known):
                self._inside_known.add(key)
            else:
                rest.append(b)
        if not rest:
            return
        new = self.kb.add_obstacles(boxes_from(rest), self.robot_id, self.now())
        if not new:
            return
        data = [[list(b.min), list(b.max)] for b in new]
        self.emit("obstacle_found", boxes=data)
        self.local("map/changed", {"boxes": data, "by": self.robot_id})
        send_via_exchange(self, Performative.INFORM, MAP, {"robot": self.robot_id,
                                                           "boxes": data})


#: a scanned box counts as part of a map box that holds it grown by this much on every side
_INSIDE_EPS = 1e-6


class MapFusionAgent(Agent):
    """Merges maps received from other robots into this robot's map."""

    name = "map_fusion"
    agency = AgencyKind.INFORMATION
    thesis_names = ("map_fusion",)

    def setup(self) -> None:
        self.on_local("map/fuse", self._fuse)

    def _fuse(self, msg: Message) -> None:
        src = str(msg.content.get("robot", "?"))
        new = self.kb.add_obstacles(boxes_from(msg.content["boxes"]), src, self.now())
        if new:
            self.local("map/changed", {"boxes": [[list(b.min), list(b.max)] for b in new],
                                       "by": src})


class TargetDetectionAgent(Agent):
    """Decides from the camera's picture whether the task's target is there."""

    name = "target_detection"
    agency = AgencyKind.INFORMATION
    thesis_names = ("target_detection",)

    def setup(self) -> None:
        self.on_local("camera/photo", self._photo)

    def _photo(self, msg: Message) -> None:
        task = str(msg.content["task"])
        photos = [o for o in self.kb.observations("photo") if o[2] == task]
        found = bool(photos and photos[-1][3].get("target_visible"))
        self.kb.store_observation(self.now(), "detection", task, {"found": found})
        self.local("target/result", {"task": task, "found": found}, to="planning")




class TaskListAgent(Agent):
    """Task list fusion, and the release of tasks whose conditions now hold."""

    name = "task_list"
    agency = AgencyKind.INFORMATION
    thesis_names = ("task_list_fusion",)

    def setup(self) -> None:
        self.on_local("tasks/fuse", self._fuse)
        self.on_local("task/done", self._done)
        self.on_local("tasks/added", self._added)
        self._added_deps: dict[str, tuple[str, ...]] | None = None
        states = self.kb.task_states()
        self._arm_release_times([tid for tid, (st, _) in states.items() if st == "pending"])
        self.after(0.0, self.evaluate)

    def _arm_release_times(self, tids: Iterable[str]) -> None:
        times = {at for tid in tids for kind, _, at in self.conditions(tid) if kind == "t"}
        for at in sorted(times):
            if at > self.now():
                self.after(at - self.now(), self.evaluate)

    def conditions(self, tid: str) -> tuple[tuple[str, str, float], ...]:
        """A task's release conditions: the mission's, or those of a task added at run time
        (released when received unless its `release:` says otherwise)."""
        try:
            return self.settings.release_conditions(tid)
        except KeyError:
            return release_conditions_of(self.kb.task(tid))

    def dependents(self, tid: str) -> tuple[str, ...]:
        """Tasks whose release waits on `tid`, those added at run time included."""
        if self._added_deps is None:
            acc: dict[str, list[str]] = {}
            for rec in self.kb.task_records():
                if rec.added is not None:
                    for dep in rec.task.release_dependencies():
                        acc.setdefault(dep, []).append(rec.task.id)
            self._added_deps = {k: tuple(v) for k, v in acc.items()}
        return self.settings.dependents(tid) + self._added_deps.get(tid, ())

    def statuses(self, tids: list[str] | None = None) -> dict[str, list[Any]]:
        """The task list as sent around (`task_list`)."""
        return task_list(self.kb, tids)

    def _added(self, msg: Message) -> None:
        """Tasks this robot learned at run time: their release times, then release them."""
        tids = [str(t) for t in msg.content.get("tasks", [])]
        self._added_deps = None
        self._arm_release_times(tids)
        self.evaluate(tids, prompt=bool(msg.content.get("prompt")))

    def _fuse(self, msg: Message) -> None:
        changed: list[str] = []
        completed = fuse_statuses(self, msg.content.get("statuses", {}), changed)
        if completed:
            self.local("tasks/completed", {"tasks": completed})
        if msg.content.get("evaluate"):
            self.evaluate()
        elif changed:
            self.evaluate([d for t in changed for d in self.dependents(t)])

    def _done(self, msg: Message) -> None:
        tid = str(msg.content["task"])
        found = msg.content.get("found")
        if found is not None:
            self.kb.set_task_found(tid, bool(found))
        self.kb.set_task_status(tid, "completed", self.now())
        self.emit("task_completed", task=tid, found=found,
                  team=list(msg.content.get("team", [self.robot_id])))
        send_via_exchange(self, Performative.INFORM, TASKS,
                          {"statuses": self.statuses([tid]), "robot": self.robot_id})
        self.local("tasks/completed", {"tasks": [tid]})
        self.evaluate(self.dependents(tid))
        self.local("mrta/trigger", {"reason": "task completion", "task": tid,
                                    "originated": True}, to="selection")

    def evaluate(self, candidates: Iterable[str] | None = None, prompt: bool = False) -> None:
        """Release every pending task (of `candidates`, default all) whose conditions hold;
        `prompt`: they come from an operator's request (its process starts without settling)."""
        states = self.kb.task_states()
        released = []
        for tid in (states if candidates is None else dict.fromkeys(candidates)):
            if tid in states and states[tid][0] == "pending" and release_ready(
                    self.conditions(tid), states, self.now()):
                self.kb.set_task_status(tid, "released", self.now())
                states[tid] = ("released", states[tid][1])
                released.append(tid)
        if released:
            self.local("mrta/trigger", {"reason": "task release", "tasks": released,
                                        "originated": False, "prompt": prompt}, to="selection")


def release_ready(conds: tuple[tuple[str, str, float], ...],
                  states: dict[str, tuple[str, bool | None]], now: float) -> bool:
    """Do all of a task's release conditions (`Settings.release_conditions`) hold, given
    every task's (status, found)? A cancelled task satisfies none, nor does one this robot
    does not know (yet)."""
    for kind, tid, at in conds:
        if kind == "t":
            if now + 1e-9 < at:
                return False
            continue
        if tid not in states:
            return False
        status, found = states[tid]
        if status == "cancelled":
            return False
        if kind == "found" and not (status == "completed" and found):
            return False
        if kind == "completed" and status != "completed":
            return False
        if kind == "released" and status == "pending":
            return False
    return True


def task_list(kb: KnowledgeBase, tids: Iterable[str] | None = None) -> dict[str, list[Any]]:
    """The task list as robots send it around: {task: [status, found]} for the mission's tasks
    past pending, and {task: [status, found, {"spec", "added", "rev"}]} for every task added at
    run time or re-prioritised, so that a robot that missed the operator learns it from a peer.

    >>> from bnmrta.core.domain import Task
    >>> kb = KnowledgeBase()
    >>> kb.put_task(Task(id="T1", skills=("driving",), target=(0, 0)), "released")
    >>> task_list(kb)
    {'T1': ['released', None]}
    >>> kb.close()
    """
    only = None if tids is None else set(tids)
    out: dict[str, list[Any]] = {}
    for rec in kb.task_records():
        tid = rec.task.id
        if only is not None and tid not in only:
            continue
        if rec.added is None and rec.rev is None:
            if rec.status != "pending":
                out[tid] = [rec.status, rec.found]
            continue
        out[tid] = [rec.status, rec.found, {
            "spec": rec.task.model_dump(mode="json"), "added": rec.added,
            "rev": None if rec.rev is None else list(rec.rev)}]
    return out


def fuse_statuses(agent: Agent, statuses: dict[str, Any],
                  changed: list[str] | None = None) -> list[str]:
    """Merge a received task list (`task_list`) into the KB: statuses only move forward (and
    never out of completed or cancelled), a task added at run time that this robot did not
    know is added, a later priority change replaces an earlier one. Returns the tasks that
    became completed, and appends every task that changed to `changed`. The agents of the
    robot hear of tasks learned (`tasks/added`) and of cancelled ones (`tasks/abandon`)."""
    completed, cancelled, learned = [], [], []
    kb = agent.kb
    for tid, entry in statuses.items():
        status, found = entry[0], entry[1]
        extra = entry[2] if len(entry) > 2 and isinstance(entry[2], dict) else None
        moved = False
        try:
            cur_status, cur_found = kb.task_state(tid)
        except KeyError:
            if extra is None or not _learn_task(agent, tid, extra):
                continue
            learned.append(tid)
            cur_status, cur_found = kb.task_state(tid)
            moved = True
        if extra is not None and extra.get("rev") is not None:
            moved = _fuse_priority(agent, tid, extra) or moved
        if found is not None and cur_found is None:
            moved = kb.set_task_found(tid, bool(found)) or moved
        if status_advances(cur_status, status):
            kb.set_task_status(tid, status, agent.now())
            moved = True
            if status == "completed":
                completed.append(tid)
            elif status == "cancelled":
                cancelled.append(tid)
                agent.emit("task_cancelled", task=tid, via="fusion")
        if moved and changed is not None:
            changed.append(tid)
    if learned:
        agent.local("tasks/added", {"tasks": learned})
    if cancelled:
        agent.local("tasks/abandon", {"tasks": cancelled, "reason": "cancelled"})
    return completed


def _learn_task(agent: Agent, tid: str, extra: dict[str, Any]) -> bool:
    """Add a task a peer's task list carries the spec of (added at run time)."""
    try:
        task = Task.model_validate(extra.get("spec"))
    except ValidationError:
        return False
    if task.id != tid or not agent.kb.add_task(task, str(extra.get("added") or "fusion")):
        return False
    agent.emit("task_added", task=tid, spec=task.model_dump(mode="json"),
               request=extra.get("added"), via="fusion")
    return True


def _fuse_priority(agent: Agent, tid: str, extra: dict[str, Any]) -> bool:
    try:
        priority = Priority(extra["spec"]["priority"])
        rev = (float(extra["rev"][0]), str(extra["rev"][1]))
    except (KeyError, TypeError, ValueError, IndexError):
        return False
    if not agent.kb.set_task_priority(tid, priority, rev):
        return False
    agent.emit("priority_changed", task=tid, priority=priority.value, request=rev[1],
               via="fusion")
    return True


class RequestAgent(Agent):
    """Takes an operator's requests into the knowledge base (receive_operator_request).

    Every request is kept once by its id (a duplicate or a replay is only acknowledged again);
    each copy is acknowledged to the sender with what the robot made of it: `applied`,
    `duplicate`, `deferred` (it names a task this robot does not know yet: applied once the
    robot learns the task, from the operator or from a peer's task list) or `refused` (the
    field and why). A request that changes the mission triggers an MRTA process, as a release
    does; a task added is released by the task list agent like any other.
    """

    name = "requests"
    agency = AgencyKind.INFORMATION
    thesis_names = ("receive_operator_request",)

    def setup(self) -> None:
        self.on_local("request", self._receive)
        self.on_local("tasks/added", self._learned)

    def _receive(self, msg: Message) -> None:
        c = msg.content
        sender = str(c.get("sender", ""))
        raw = c.get("request")
        if node_of(sender) != OPERATOR_NODE or not isinstance(raw, dict):
            return
        reply = str(c.get("reply_to") or sender)
        rid = str(raw.get("id", ""))
        kept = self.kb.request_status(rid)
        if kept is not None:
            self._ack(reply, rid, "duplicate" if kept[0] == "applied" else kept[0], *kept[1:])
            return
        issued = float(c.get("issued", self.now()))
        with self.kb.transaction():     # the request's effect and its record: one commit
            try:
                req = validate_request(raw)
            except ValidationError as e:
                err = e.errors()[0]
                where = ".".join(str(p) for p in err["loc"] if p != raw.get("op")) or None
                verdict: tuple[str, str | None, str] = ("refused", where, err["msg"])
            else:
                verdict = self.apply(req, issued)
            self.kb.record_request(rid, self.now(), str(raw.get("op")), raw, issued, *verdict)
        self.emit("request_received", request=rid, op=raw.get("op"), status=verdict[0],
                  spec=raw)
        self._ack(reply, rid, *verdict)

    def _ack(self, reply: str, rid: str, status: str, field: str | None, message: str) -> None:
        send_via_exchange(self, Performative.REFUSE if status == "refused" else
                          Performative.AGREE, OPS_ACK,
                          {"request": rid, "robot": self.robot_id, "status": status,
                           "field": field, "message": message}, reply)

    def _learned(self, msg: Message) -> None:
        """Tasks became known: apply the requests that waited for them."""
        for kept in self.kb.requests("deferred"):
            try:
                req = validate_request(kept["doc"])
            except ValidationError:
                continue
            status, _, _ = self.apply(req, float(kept["issued"] or kept["t"]))
            if status != "deferred":
                self.kb.set_request_status(str(kept["id"]), status)

    # ------------------------------------------------------------------ applying
    def apply(self, req: Request, issued: float) -> tuple[str, str | None, str]:
        """Take a request into the KB: (status, field, message) of the acknowledgement."""
        known = self.kb.task_states()
        if isinstance(req, AddTask):
            return self._add(req, known)
        if isinstance(req, CancelTask | SetPriority):
            if req.task not in known:
                return "deferred", "task", f"task {req.task!r} is not known here yet"
            return self._cancel(req) if isinstance(req, CancelTask) else \
                self._priority(req, issued)
        problem = request_problem(req, self.settings.mission, known)
        if problem is not None:
            return "refused", problem[0], problem[1]
        return self._service(req)

    def _add(self, req: AddTask, known: dict[str, tuple[str, bool | None]]) \
            -> tuple[str, str | None, str]:
        task = req.task
        if task.id in known:
            mine = self.kb.task(task.id)
            if mine.model_copy(update={"priority": task.priority}) == task:
                if self.kb.task_record(task.id).added == req.id:
                    # this very request's task, learned from a peer's task list before the
                    # request itself arrived (the MRTA process it started announced it): its
                    # effect is here, as if taken in now
                    return "applied", None, "task learned from a peer first"
                return "duplicate", None, "task known already"
            return "refused", "task.id", f"task {task.id!r} exists already"
        problem = request_problem(req, self.settings.mission, known)
        if problem is not None:
            if problem[0] == "task.release" and problem[1].startswith("names unknown task"):
                return "deferred", *problem
            return "refused", *problem
        self.kb.add_task(task, req.id)
        self.emit("task_added", task=task.id, spec=task.model_dump(mode="json"),
                  request=req.id, via="request")
        self.local("tasks/added", {"tasks": [task.id], "prompt": True})
        return "applied", None, ""

    def _cancel(self, req: CancelTask) -> tuple[str, str | None, str]:
        status = self.kb.task_state(req.task)[0]
        if not self.kb.set_task_status(req.task, "cancelled", self.now()):
            return "applied", None, f"task {req.task} was {status} already"
        if self.kb.robot_record(self.robot_id).task == req.task:
            self.kb.update_robot(self.robot_id, task=None, set_task=True)
        self.emit("task_cancelled", task=req.task, request=req.id, via="request")
        self.local("tasks/abandon", {"tasks": [req.task], "reason": "cancelled"})
        self._share([req.task])
        self._trigger(f"task cancelled: {req.task}")
        return "applied", None, ""

    def _priority(self, req: SetPriority, issued: float) -> tuple[str, str | None, str]:
        if not self.kb.set_task_priority(req.task, req.priority, (issued, req.id)):
            return "applied", None, "a later priority change was applied already"
        self.emit("priority_changed", task=req.task, priority=req.priority.value,
                  request=req.id, via="request")
        self._share([req.task])
        self._trigger(f"priority change: {req.task}")
        return "applied", None, ""

    def _service(self, req: RobotOut | RobotIn) -> tuple[str, str | None, str]:
        out = isinstance(req, RobotOut)
        if self.kb.robot_record(req.robot).out_of_service == out:
            return "applied", None, f"robot {req.robot} was {'out of' if out else 'in'} " \
                                    "service already"
        self.kb.update_robot(req.robot, out_of_service=out)
        held = self.kb.robot_record(req.robot).task
        if out and held is not None:
            self.kb.update_robot(req.robot, task=None, set_task=True)
            if req.robot == self.robot_id:
                self.local("tasks/abandon", {"tasks": [held], "reason": "out of service"})
        self.emit("robot_out_of_service" if out else "robot_returned", of=req.robot,
                  request=req.id)
        self._trigger(f"robot {'out of' if out else 'back in'} service: {req.robot}")
        return "applied", None, ""

    def _share(self, tids: list[str]) -> None:
        send_via_exchange(self, Performative.INFORM, TASKS,
                          {"statuses": task_list(self.kb, tids), "robot": self.robot_id})

    def _trigger(self, reason: str) -> None:
        """One deliberate event: its process starts without the settle (`request_settle`)."""
        self.local("mrta/trigger", {"reason": reason, "originated": False, "prompt": True},
                   to="selection")
