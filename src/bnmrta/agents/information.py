"""The information agency (Sec. 7.3): exchange, map update and fusion, target detection, task list.

`ExchangeAgent` is the robot's one door to the network: the thesis's many ``receive_*`` and
``send_*`` agents are its handlers (docs/agents.md has the mapping). It drops duplicated
messages (the network may repeat them), files what arrives in the KB and hands it to the agent
that acts on it over the local bus.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from typing import Any

from bnmrta.agents.execution import boxes_from
from bnmrta.agents.framework import AgencyKind, Agent
from bnmrta.agents.leadership import current_leader
from bnmrta.core.domain import Box
from bnmrta.kb import TASK_STATUSES
from bnmrta.runtime.base import Message, Performative
from bnmrta.topics import ACK, AWARD, CFP, EXECUTE, MAP, NEED, POSE, TASKS


def award_key(content: dict[str, Any], rank: int) -> tuple[int, int]:
    """Later rounds win; in one round the better-ranked auctioneer wins."""
    return (int(content["round"]), -rank)


class ExchangeAgent(Agent):
    """Information exchange: every receive_* and send_* agent of Sec. 7.6 as one agent."""

    name = "exchange"
    agency = AgencyKind.INFORMATION
    thesis_names = ("receive_coop_robot_list", "receive_execute_task", "receive_map",
                    "receive_need_task_allocation", "receive_task", "receive_task_list",
                    "send_auctioneer_selection", "send_pose", "send_success_rate")
    crucial = True

    def setup(self) -> None:
        self._seen: deque[str] = deque(maxlen=512)
        self._seen_set: set[str] = set()
        for topic, h in ((CFP, self.receive_cfp), (AWARD, self.receive_task),
                         (EXECUTE, self.receive_execute_task), (MAP, self.receive_map),
                         (TASKS, self.receive_task_list), (POSE, self.receive_pose),
                         (NEED, self.receive_need_task_allocation)):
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
        the live benchmark compares with the announcement."""
        c = msg.content
        self.kb.store_observation(self.now(), "award_received", None,
                                  {"process": c["process"], "round": c["round"]})
        self._note_round(c)
        reply = str(c.get("reply_to") or msg.sender)
        key = award_key(c, self.settings.rank(str(c["auctioneer"])))
        held = self.kb.get_meta("award_key")
        ack = {"process": c["process"], "robot": self.robot_id}
        if held is not None and tuple(held) > key:
            # superseded: say what this robot holds under the later award, so that auctioneer
            # does not start another team on it (two auctioneers for a while, under loss)
            holding = self.kb.robot_record(self.robot_id).task
            self.send(Performative.AGREE, ACK, {**ack, "stale": True, "holding": holding}, reply)
            return
        if held is not None and tuple(held) == key:
            # a retried or replayed copy of the award already adopted: only acknowledge it
            # (adopting it again would restore a task this robot has finished since)
            self.send(Performative.AGREE, ACK, ack, reply)
            return
        mine, team = None, []
        for tid, robots in c["assignments"].items():
            if self.robot_id in robots:
                mine, team = tid, list(robots)
        carrying = self.kb.get_meta("carrying")
        holding = carrying if carrying and carrying != mine else mine  # a carry is finished
        with self.kb.transaction():
            self.kb.set_meta("award_key", list(key))
            self.kb.set_meta("award", {"process": c["process"], "round": c["round"],
                                       "task": mine, "team": team})
            # the whole allocation goes into the robot list: whoever is auctioneer next knows
            # who holds what, even for robots whose bids it will miss
            held = {r: t for t, rs in c["assignments"].items() for r in rs}
            self.kb.set_robot_tasks({**{str(rid): held.get(rid)
                                        for rid in set(c.get("bidders", [])) | set(held)},
                                     self.robot_id: holding})
            self.kb.set_holders(c["assignments"])
        self.local("award", {"process": c["process"], "task": mine, "team": team},
                   to="planning")
        self.local("coop/team", {"task": mine, "team": team, "process": c["process"]},
                   to="coordination")
        # tasks of the award this robot knows are done: their new teams must not start them
        states = self.kb.task_states()
        done = {t: list(states[t]) for t in c["assignments"]
                if t in states and states[t][0] == "completed"}
        ack["holding"] = holding
        self.send(Performative.AGREE, ACK, {**ack, "statuses": done} if done else ack, reply)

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

    def receive_pose(self, msg: Message) -> None:
        """Robot list fusion at a coordinator: the sender's pose, state and held task."""
        c = msg.content
        rid = str(c["robot"])
        if rid == self.robot_id:
            return
        try:
            self.kb.update_robot(rid, position=(float(c["pose"][0]), float(c["pose"][1])),
                                 battery=float(c["battery"]), failed=bool(c["failed"]),
                                 seen_at=self.now(), task=c.get("task"), set_task=True)
        except KeyError:
            return

    def receive_need_task_allocation(self, msg: Message) -> None:
        self.local("mrta/need", dict(msg.content), to="selection")

    # ------------------------------------------------------------------ send_*
    def send_pose(self) -> None:
        """Tell the robots that coordinate this one where it is (send_pose)."""
        rec = self.kb.robot_record(self.robot_id)
        self.kb.update_robot(self.robot_id, seen_at=self.now())
        content = {"robot": self.robot_id, "pose": list(rec.position), "battery": rec.battery,
                   "failed": rec.failed, "task": rec.task}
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

    def _scan(self, msg: Message) -> None:
        known = self.kb.obstacles()
        seen = [b for b in boxes_from(msg.content["boxes"])
                if not any(_inside(b, k) for k in known)]   # parts of what the map has
        new = self.kb.add_obstacles(seen, self.robot_id, self.now())
        if not new:
            return
        data = [[list(b.min), list(b.max)] for b in new]
        self.emit("obstacle_found", boxes=data)
        self.local("map/changed", {"boxes": data, "by": self.robot_id})
        send_via_exchange(self, Performative.INFORM, MAP, {"robot": self.robot_id,
                                                           "boxes": data})


def _inside(b: Box, k: Box, eps: float = 1e-6) -> bool:
    return (k.min[0] - eps <= b.min[0] and k.min[1] - eps <= b.min[1]
            and b.max[0] <= k.max[0] + eps and b.max[1] <= k.max[1] + eps)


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
        states = self.kb.task_states()
        times = {at for tid, (st, _) in states.items() if st == "pending"
                 for kind, _, at in self.settings.release_conditions(tid) if kind == "t"}
        for at in sorted(times):
            if at > self.now():
                self.after(at - self.now(), self.evaluate)
        self.after(0.0, self.evaluate)

    def statuses(self, tids: list[str] | None = None) -> dict[str, list[Any]]:
        """The task list as sent around: {task: [status, found]} for tasks past pending."""
        out: dict[str, list[Any]] = {}
        for rec in self.kb.task_records(("released", "completed")):
            if tids is None or rec.task.id in tids:
                out[rec.task.id] = [rec.status, rec.found]
        return out

    def _fuse(self, msg: Message) -> None:
        changed: list[str] = []
        completed = fuse_statuses(self, msg.content.get("statuses", {}), changed)
        if completed:
            self.local("tasks/completed", {"tasks": completed})
        if msg.content.get("evaluate"):
            self.evaluate()
        elif changed:
            self.evaluate([d for t in changed for d in self.settings.dependents(t)])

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
        self.evaluate(self.settings.dependents(tid))
        self.local("mrta/trigger", {"reason": "task completion", "task": tid,
                                    "originated": True}, to="selection")

    def evaluate(self, candidates: Iterable[str] | None = None) -> None:
        """Release every pending task (of `candidates`, default all) whose conditions hold."""
        states = self.kb.task_states()
        released = []
        for tid in (states if candidates is None else dict.fromkeys(candidates)):
            if states[tid][0] == "pending" and release_ready(
                    self.settings.release_conditions(tid), states, self.now()):
                self.kb.set_task_status(tid, "released", self.now())
                states[tid] = ("released", states[tid][1])
                released.append(tid)
        if released:
            self.local("mrta/trigger", {"reason": "task release", "tasks": released,
                                        "originated": False}, to="selection")


def release_ready(conds: tuple[tuple[str, str, float], ...],
                  states: dict[str, tuple[str, bool | None]], now: float) -> bool:
    """Do all of a task's release conditions (`Settings.release_conditions`) hold, given
    every task's (status, found)?"""
    for kind, tid, at in conds:
        if kind == "t":
            if now + 1e-9 < at:
                return False
            continue
        status, found = states[tid]
        if kind == "found" and not (status == "completed" and found):
            return False
        if kind == "completed" and status != "completed":
            return False
        if kind == "released" and status == "pending":
            return False
    return True


def fuse_statuses(agent: Agent, statuses: dict[str, Any],
                  changed: list[str] | None = None) -> list[str]:
    """Merge a received task list into the KB (statuses only move forward); returns the tasks
    that became completed, and appends every task that changed to `changed`."""
    completed = []
    kb = agent.kb
    for tid, (status, found) in statuses.items():
        try:
            cur_status, cur_found = kb.task_state(tid)
        except KeyError:
            continue
        moved = False
        if found is not None and cur_found is None:
            moved = kb.set_task_found(tid, bool(found))
        if TASK_STATUSES.index(status) > TASK_STATUSES.index(cur_status):
            kb.set_task_status(tid, status, agent.now())
            moved = True
            if status == "completed":
                completed.append(tid)
        if moved and changed is not None:
            changed.append(tid)
    return completed
