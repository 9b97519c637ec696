"""Claims: a robot about to start a task makes sure no other robot holds it under another award.

An auctioneer knows who holds what only as far as its messages got through. Under heavy loss
two auctioneers can be elected for a while, or one can miss what a robot out of touch holds, and
award a task someone is still doing. When every robot acknowledged an award (it says so:
`unanimous`), nobody follows another, and the new team starts at once. Otherwise each member
first *claims* the task: it broadcasts the claim with its award's key `claim_tries` times, one
`ack_timeout` apart, and starts only if no robot objected meanwhile. A robot that holds the task
under a better award (a later round, or the better-ranked auctioneer in the same round:
`information.award_key`) objects, three times per claim it hears, and so does one that knows
the task is done (with its status), or is carrying its target; one that holds it under a worse
award lets it go at once (its planning agent stops, and asks for an MRTA process so the
auctioneers learn it is free). Members of one team ignore each other (one may have adopted a
re-award of the same team a moment before the other), and a claim goes on, not over, when its
task is awarded again meanwhile.

The claim agent holds this protocol; the planning agent asks it before it begins
(`claim/request`) and hears back `claim/granted`, `claim/lost` or `claim/yield`.
"""

from __future__ import annotations

from typing import Any

from bnmrta.agents.framework import AgencyKind, Agent
from bnmrta.agents.information import send_via_exchange
from bnmrta.runtime.base import Message, Performative
from bnmrta.topics import CLAIM

#: how many times a robot that holds the task under a better award objects to each claim heard
OBJECTIONS = 3


class ClaimAgent(Agent):
    """Claims tasks before they are started; objects to, or yields to, other robots' claims."""

    name = "claims"
    agency = AgencyKind.DECISION
    thesis_names = ("(claims before a start: added against split auctions, docs/agents.md)",)

    def setup(self) -> None:
        self.pending: dict[str, Any] | None = None
        self.on_local("claim/request", self._request)
        self.on(CLAIM, self._heard, [Performative.INFORM])

    # ------------------------------------------------------------------ own claims
    def _request(self, msg: Message) -> None:
        c = msg.content
        p = self.pending
        if p is not None and p["task"] == str(c["task"]):
            # awarded the same task again meanwhile: the claim goes on, under the new award
            p.update(key=list(c["key"]), process=c["process"])
            return
        self.pending = {"task": str(c["task"]), "key": list(c["key"]),
                        "process": c["process"], "tries": 0}
        self._send()

    def _send(self) -> None:
        p = self.pending
        if p is None:
            return
        if p["tries"] >= self.settings.claim_tries:
            self.pending = None
            self.local("claim/granted", {"task": p["task"], "process": p["process"]},
                       to="planning")
            return
        p["tries"] += 1
        send_via_exchange(self, Performative.INFORM, CLAIM,
                          {"task": p["task"], "key": p["key"], "robot": self.robot_id})
        tries = p["tries"]
        self.after(self.settings.ack_timeout, lambda: self._again(p, tries))

    def _again(self, p: dict[str, Any], tries: int) -> None:
        if self.pending is p and p["tries"] == tries:
            self._send()

    def _lose(self, by: str) -> None:
        p = self.pending
        assert p is not None
        self.pending = None
        self.emit("claim_lost", task=p["task"], to=by)
        self.local("claim/lost", {"task": p["task"], "process": p["process"], "by": by},
                   to="planning")

    # ------------------------------------------------------------------ others' claims
    def _heard(self, msg: Message) -> None:
        c = msg.content
        who, task, key = str(c["robot"]), str(c["task"]), tuple(c["key"])
        if who == self.robot_id:
            return
        p = self.pending
        team = (self.kb.get_meta("award") or {}).get("team") or ()
        if c.get("object"):
            if p is not None and p["task"] == task and (
                    c.get("done") or c.get("carrying") or (key > tuple(p["key"])
                                                           and who not in team)):
                if c.get("done"):
                    self.local("tasks/fuse", {"statuses": {task: c["done"]}}, to="task_list")
                self._lose(who)
            return
        state = self.kb.task_states().get(task)
        if state is not None and state[0] == "completed":
            self._object(who, task, key, done=list(state))     # done already: nobody starts it
            return
        if self.kb.get_meta("carrying") == task:
            self._object(who, task, key, carrying=True)        # it has the target on board
            return
        mine = self.kb.get_meta("award") or {}
        held = self.kb.get_meta("award_key")
        if mine.get("task") != task or held is None or tuple(held) == key \
                or who in (mine.get("team") or ()):
            return                 # not ours, or a team mate's (its award may be a step ahead)
        if tuple(held) > key:
            self._object(who, task, tuple(held))
            return
        if p is not None and p["task"] == task:
            self._lose(who)
        self.emit("task_yielded", task=task, to=who)
        self.local("claim/yield", {"task": task, "by": who}, to="planning")

    def _object(self, who: str, task: str, key: tuple[Any, ...],
                done: list[Any] | None = None, carrying: bool = False) -> None:
        content: dict[str, Any] = {"task": task, "key": list(key), "robot": self.robot_id,
                                   "object": True}
        if done is not None:
            content["done"] = done
        if carrying:
            content["carrying"] = True
        for _ in range(OBJECTIONS):
            send_via_exchange(self, Performative.INFORM, CLAIM, content, who)
