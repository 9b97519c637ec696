"""The MRTA process: auctioneer selection, announcement, submission, selection, award.

One process (Sec. 6.6, Chapter 8):

1. A trigger (task release or completion, robot failure, obstacle found, a held task's rate
   below the threshold, an auctioneer elected) reaches the auctioneer: `SelectionAgent`
   (auctioneer_selection) knows who that is, and starts an election when it is silent.
2. Announcement: the auctioneer (`AuctioneerAgent`, task_allocation) sends a CFP with the open
   tasks and its task list.
3. Submission: every robot's success-rate agent computes its rates from its own KB and
   proposes them. Bids that are not in by `bid_timeout` are missing: a missing robot keeps the
   task it holds (it may only be out of touch) unless it has been silent past the liveness
   timeout, when its task is offered again.
4. Selection with the mission's allocator (`allocation:`, exact by default), then award: the
   whole allocation goes to every bidder and is retried until acknowledged; only then are the
   new holders told to execute, so a task is never driven to by its old and new holder at once.

Set-ups (Figs. 7.2-7.8): centralized, a fixed auctioneer on the controller; decentralized, the
team leaders relay announcements, bids and awards for their teams (`TeamLeaderAgent`) and the
auctioneer is the first leader alive; distributed, every robot may be the auctioneer, which is
elected (bully algorithm on the robot order) and re-elected when it falls silent.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from bnmrta.agents.framework import AgencyKind, Agent
from bnmrta.agents.information import fuse_statuses, send_via_exchange, task_list
from bnmrta.agents.leadership import candidates
from bnmrta.allocation import Allocation, AllocationProblem
from bnmrta.allocation.result import make_allocation
from bnmrta.core.domain import ALLOCATORS, Mission, Robot, Task
from bnmrta.evaluation.policies import allocator
from bnmrta.kb import KnowledgeBase
from bnmrta.runtime.base import Message, Performative, TimerHandle
from bnmrta.topics import (
    ACK,
    ALIVE,
    ANNOUNCE,
    AWARD,
    BEAT,
    BID,
    CFP,
    ELECTION,
    EXECUTE,
    LIVELINESS,
    NEED,
    RELAY,
)


def allocate(mission: Mission, robots: list[Robot], tasks: list[Task],
             rates: np.ndarray[Any, Any], carried: Mapping[str, str] | None = None
             ) -> tuple[dict[str, list[str]], dict[str, Any]]:
    """Rules I-VI on a rate table with the mission's allocator (`allocation:`, exact unless it
    says otherwise); the assignments and its report. A plug-in's answer is checked against
    Rules I-III before anyone is told.

    `carried` maps a robot to the task whose target it is carrying: that pair is the only one
    open to either (a target set down on the way is lost to whoever goes to the task's point
    to pick it up), so the carrier keeps its task while its rate stays above the threshold."""
    m = mission.model_copy(update={"robots": tuple(robots)})
    problem = AllocationProblem.from_mission(m, tasks, rates, [r.id for r in robots])
    if carried:
        problem = _carriers_only(problem, carried)
    solve = allocator(mission.allocation)
    t0 = time.perf_counter()
    result = solve(problem, seed=mission.seed, time_limit=None)
    if mission.allocation not in ALLOCATORS:
        result = _checked(problem, result, mission.allocation)
    info = {"solver": result.solver, "optimal": result.optimal,
            "objective": result.objective, "seconds": time.perf_counter() - t0}
    return {t: list(rs) for t, rs in result.assignments.items()}, info


def _carriers_only(problem: AllocationProblem, carried: Mapping[str, str]) -> AllocationProblem:
    """The problem with each carried task open to its carrier only, and the carrier to it only."""
    allowed = np.ones((problem.n_robots, problem.n_tasks), dtype=np.bool_) \
        if problem.allowed is None else problem.allowed.copy()
    for rid, tid in carried.items():
        if rid in problem.robots and tid in problem.tasks:
            r, t = problem.robots.index(rid), problem.tasks.index(tid)
            keep = allowed[r, t]
            allowed[:, t] = False
            allowed[r, :] = False
            allowed[r, t] = keep
    return dataclasses.replace(problem, allowed=allowed)


def _checked(problem: AllocationProblem, result: object, name: str) -> Allocation:
    """A plug-in allocator's result rebuilt from its assignments (which checks Rules I-III)."""
    if not isinstance(result, Allocation):
        raise ValueError(f"allocator {name!r} must return an Allocation, not {result!r}")
    index = {t: i for i, t in enumerate(problem.tasks)}
    robot = {r: i for i, r in enumerate(problem.robots)}
    teams = {index[t]: tuple(robot[r] for r in rs) for t, rs in result.assignments.items()}
    return make_allocation(problem, teams, solver=result.solver, optimal=result.optimal,
                           status=result.status, seconds=result.seconds, gap=result.gap)


class SelectionAgent(Agent):
    """Knows the auctioneer; elects one when it falls silent (auctioneer_selection)."""

    name = "selection"
    agency = AgencyKind.DECISION
    thesis_names = ("auctioneer_selection",)
    crucial = True

    def setup(self) -> None:
        cands = candidates(self)
        self.coordinator: str = str(self.kb.get_meta("coordinator") or (cands[0] if cands
                                                                         else ""))
        self.term = int(self.kb.get_meta("term", 0))
        self.kb.set_meta("coordinator", self.coordinator)
        if self.kb.get_meta("coordinator_since") is None:
            self.kb.set_meta("coordinator_since", self.now())
        self.last_beat = self.now()
        self.electing = False
        self.got_alive = False
        self.pending: dict[str, Any] | None = None
        self.on(BEAT, self._beat, [Performative.INFORM])
        self.on(ANNOUNCE, self._announce, [Performative.INFORM])
        self.on(ELECTION, self._election, [Performative.REQUEST])
        self.on(ALIVE, lambda m: setattr(self, "got_alive", True), [Performative.AGREE])
        self.on_local("mrta/trigger", self._trigger)
        self.on_local("mrta/need", self._need)
        self.on_local("mrta/cfp_seen", self._cfp_seen)
        self.every(self.settings.coordinator_period, self._tick, first=0.0)

    # ------------------------------------------------------------------ who coordinates
    @property
    def is_coordinator(self) -> bool:
        return self.coordinator == self.robot_id

    @property
    def candidate(self) -> bool:
        return self.robot_id in candidates(self)

    def _adopt(self, who: str, term: int) -> None:
        if who != self.coordinator or term != self.term:
            was = self.coordinator
            self.coordinator, self.term = who, max(term, self.term)
            self.kb.set_meta("coordinator", who)
            if who != was:
                # since when the robots' poses go to `who` (how long one can have been silent)
                self.kb.set_meta("coordinator_since", self.now())
            self.kb.set_meta("term", self.term)
            if was == self.robot_id and who != self.robot_id:
                self.emit("auctioneer_stepped_down", to=who)
        self.last_beat = self.now()
        self.electing = False

    def _better(self, who: str, term: int) -> bool:
        r = self.settings.rank
        return term > self.term or (term == self.term and r(who) <= r(self.coordinator))

    def _tick(self) -> None:
        if self.is_coordinator:
            self.send(Performative.INFORM, BEAT, {"coordinator": self.robot_id,
                                                  "term": self.term})
            return
        if self.settings.system.kind == "centralized":
            return
        if self.now() - self.last_beat > self.settings.coordinator_timeout:
            self.start_election()

    def _beat(self, msg: Message) -> None:
        who, term = str(msg.content["coordinator"]), int(msg.content["term"])
        if who == self.robot_id:
            return
        r = self.settings.rank
        if self.candidate and r(self.robot_id) < r(who) and self.settings.system.kind != \
                "centralized":
            self.start_election()          # bully: a better candidate is alive
            return
        if self._better(who, term) or who == self.coordinator:
            self._adopt(who, term)

    def _announce(self, msg: Message) -> None:
        who, term = str(msg.content["coordinator"]), int(msg.content["term"])
        if who != self.robot_id and (self._better(who, term) or term >= self.term):
            self._adopt(who, term)

    def _election(self, msg: Message) -> None:
        frm = str(msg.content["from"])
        if self.candidate and self.settings.rank(self.robot_id) < self.settings.rank(frm):
            self.send(Performative.AGREE, ALIVE, {"from": self.robot_id}, frm)
            self.start_election()

    def start_election(self) -> None:
        """Bully election on the robot order: ask the better candidates, else take over."""
        if self.electing:
            return
        self.electing = True
        self.got_alive = False
        r = self.settings.rank
        higher = [c for c in candidates(self) if r(c) < r(self.robot_id)]
        self.emit("election_started", coordinator_was=self.coordinator)
        for c in higher:
            send_via_exchange(self, Performative.REQUEST, ELECTION,
                              {"from": self.robot_id, "term": self.term}, c)
        self.after(self.settings.election_timeout, self._election_result)

    def _election_result(self) -> None:
        if not self.electing:
            return
        if not self.got_alive and self.candidate:
            self._become()
            return
        # someone better is alive: give it time to announce, then try again
        self.last_beat = self.now()
        self.electing = False

    def _become(self) -> None:
        self.term += 1
        self._adopt(self.robot_id, self.term)
        self.kb.set_meta("term", self.term)
        self.emit("auctioneer_elected", term=self.term)
        self.send(Performative.INFORM, ANNOUNCE, {"coordinator": self.robot_id,
                                                  "term": self.term})
        self.local("mrta/start", {"reasons": ["auctioneer elected"]}, to="task_allocation")

    # ------------------------------------------------------------------ triggers
    def _trigger(self, msg: Message) -> None:
        c = dict(msg.content)
        if self.is_coordinator:
            self.local("mrta/start", {"reasons": [c["reason"]], "prompt": bool(c.get("prompt"))},
                       to="task_allocation")
            return
        if not c.get("originated"):
            return
        self.pending = {"reason": c["reason"], "tries": 0, "since": self.now()}
        self._send_need()

    def _send_need(self) -> None:
        p = self.pending
        if p is None:
            return
        if self.is_coordinator:
            self.local("mrta/start", {"reasons": [p["reason"]]}, to="task_allocation")
            self.pending = None
            return
        p["tries"] += 1
        # the task list goes along: the completion that makes this robot ask may be news the
        # auctioneer missed, and without it the auctioneer would see nothing to allocate
        send_via_exchange(self, Performative.REQUEST, NEED,
                          {"reason": p["reason"], "origin": self.robot_id,
                           "statuses": task_list(self.kb)}, self.coordinator)
        tries = p["tries"]
        self.after(self.settings.need_timeout, lambda: self._need_timeout(tries))

    def _need_timeout(self, tries: int) -> None:
        p = self.pending
        if p is None or p["tries"] != tries:
            return
        if tries >= self.settings.need_retries:
            self.emit("need_abandoned", reason=p["reason"])
            self.pending = None
            self.after(self.settings.need_timeout * self.settings.need_retries,
                       self._need_again)
            return
        if tries >= 2 and self.settings.system.kind != "centralized":
            self.start_election()
        self._send_need()

    def _need_again(self) -> None:
        """Some time after a request nobody answered: ask again while a released task has
        no holder that this robot knows of. Under heavy loss every try of a request can be
        lost, and the completion that released the task with it; a task nobody asks for
        would wait for ever."""
        if self.pending is not None or self.is_coordinator:
            return
        if unheld_released(self.kb):
            self.pending = {"reason": "unallocated task", "tries": 0, "since": self.now()}
            self._send_need()

    def _need(self, msg: Message) -> None:
        if self.is_coordinator:
            self.local("mrta/start", {"reasons": [str(msg.content.get("reason"))]},
                       to="task_allocation")

    def _cfp_seen(self, msg: Message) -> None:
        if int(msg.content.get("round", 0)) < int(self.kb.get_meta("round_seen", 0)):
            return      # an old announcement (a late copy): its auctioneer may be long gone
        self.pending = None
        who = str(msg.content["auctioneer"])
        if who == self.coordinator:
            self.last_beat = self.now()     # its announcement shows it alive, as a beat does
        if who != self.coordinator and self.settings.rank(who) < self.settings.rank(
                self.coordinator) and who != self.robot_id:
            self._adopt(who, self.term)


class AuctioneerAgent(Agent):
    """Collects success rates and allocates tasks with the mission's allocator (task_allocation)."""

    name = "task_allocation"
    agency = AgencyKind.DECISION
    thesis_names = ("task_allocation",)
    crucial = True

    def setup(self) -> None:
        self.proc: dict[str, Any] | None = None
        self.queue: list[str] = []
        self._starting = False
        #: an operator's request is queued: the next process waits `request_settle` only
        self._prompt = False
        self._begin_at = 0.0
        self._begin_timer: TimerHandle | None = None
        self._last_start = -1e9
        self._starts: deque[float] = deque(maxlen=max(1, self.settings.process_burst))
        #: how long bids are awaited: bid_timeout, longer while bids arrive late
        self.window = self.settings.bid_timeout
        self._closed: deque[str] = deque(maxlen=4)      # processes whose bidding closed
        self._late = False
        self.on_local("mrta/start", self._start)
        self.on(BID, self._bid, [Performative.PROPOSE])
        self.on(ACK, self._ack, [Performative.AGREE])
        self.reported_silent: set[str] = set()
        #: robots taken for silent and heard again since, with when (see `_liveness`)
        self.heard_again: dict[str, float] = {}
        #: robots whose process is known to be gone (a live runtime's liveliness)
        self.gone: set[str] = set()
        self.on(LIVELINESS, self._presence, [Performative.INFORM])
        self.every(self.settings.pose_period, self._liveness)
        if self.incarnation > 0:
            # a backup took over: whatever was open or arrived meanwhile is lost, so run anew
            self.after(0.0, lambda: self._queue(["resumed after takeover"]))

    def _presence(self, msg: Message) -> None:
        """A live runtime's word that a robot's process appeared or is gone (no message in
        simulation, where a crashed robot is known dead only by its silence)."""
        node = str(msg.content.get("node"))
        if msg.content.get("alive"):
            self.gone.discard(node)
        else:
            self.gone.add(node)

    def _liveness(self) -> None:
        """As auctioneer, notice robots that hold a task but fell silent (robot failure),
        those never heard from since this robot became the auctioneer included (the old
        auctioneer's poses went to itself)."""
        if self.kb.get_meta("coordinator") != self.robot_id:
            return
        now = self.now()
        silent = []
        for rid, task in self.kb.robot_holdings():
            if rid == self.robot_id or not self._silent(rid, now):
                if rid in self.reported_silent:     # heard again: it may fall silent again
                    self.reported_silent.discard(rid)
                    self.heard_again[rid] = now
            elif task and rid not in self.reported_silent:
                silent.append(rid)
        if silent:
            self.reported_silent.update(silent)
            self.emit("robots_silent", robots=silent)
            self._queue([f"robot silent: {', '.join(silent)}"])
            return
        self.heard_again = {r: t for r, t in self.heard_again.items()
                            if now - t <= self.settings.liveness_timeout}
        if self.heard_again and self.proc is None and unheld_released(self.kb):
            # a robot taken for silent (its poses lost) is there after all, and a task it
            # could help with was left without a team meanwhile: allocate again
            back = sorted(self.heard_again)
            self.heard_again = {}
            self._queue([f"robot heard again: {', '.join(back)}"])

    @property
    def decentralized(self) -> bool:
        return self.settings.system.kind == "decentralized"

    def _start(self, msg: Message) -> None:
        self._queue([str(r) for r in msg.content.get("reasons", [])],
                    prompt=bool(msg.content.get("prompt")))

    def _queue(self, reasons: list[str], prompt: bool = False) -> None:
        """Queue the reasons of a process; start one after the settle (`request_settle` when
        an operator's request is among them: a start already due later is brought forward,
        and the burst limit does not hold it back, though it counts in it: an operator's
        request is one deliberate event, not a livelock of processes)."""
        for r in reasons:
            if r not in self.queue:
                self.queue.append(r)
        self._prompt = self._prompt or prompt
        if prompt and self.proc is not None and self.proc["phase"] == "bidding" \
                and not self.proc["prompted"]:
            self._supersede()
        if self.proc is not None or (self._starting and not prompt):
            return
        settle = self.settings.request_settle if self._prompt else self.settings.settle
        if self._starting and self._begin_at <= self.now() + settle:
            return
        wait = max(settle, self._last_start + self.settings.min_interval - self.now(),
                   0.0 if self._prompt else self._throttle())
        if self._starting:
            if self._begin_at <= self.now() + wait:
                return
            self.cancel(self._begin_timer)
        self._starting = True
        self._begin_at = self.now() + wait
        self._begin_timer = self.after(wait, self._begin)

    def _supersede(self) -> None:
        """An operator's request while the open process still collects bids: that process
        is dropped and the request's starts at once, offering every released task, the
        dropped one's too, with its reasons first (its bids did not price what the request
        changed; waiting for it to award and execute first held the request back by
        most of a round). Late bids of the dropped process are ignored. A process started
        for a request is not dropped for the next one, which waits for its award: requests
        coming faster than a bid window would otherwise drop each other's processes, and
        none would ever award."""
        p = self.proc
        assert p is not None
        self.cancel(p.get("deadline"))
        self.proc = None
        self.kb.set_meta("open_process", None)
        self.queue = [r for r in p["reasons"] if r not in self.queue] + self.queue
        self.emit("process_aborted", process=p["pid"],
                  reason="superseded by an operator's request")

    def _throttle(self) -> float:
        """How long the next process must wait to keep within `process_burst` starts per
        `process_window` seconds (0 when it may start)."""
        if len(self._starts) < (self._starts.maxlen or 1):
            return 0.0
        wait = self._starts[0] + self.settings.process_window - self.now()
        if wait > 0.0:
            self.emit("processes_throttled", wait=wait, burst=self.settings.process_burst,
                      window=self.settings.process_window)
        return wait

    # ------------------------------------------------------------------ announcement
    def _begin(self) -> None:
        self._starting = False
        prompted, self._prompt = self._prompt, False
        if self.proc is not None or not self.queue:
            return
        if self.kb.get_meta("coordinator") != self.robot_id:
            self.queue.clear()
            return
        reasons, self.queue = self.queue, []
        self._last_start = self.now()
        rnd = int(self.kb.get_meta("round_seen", 0)) + 1
        self.kb.set_meta("round_seen", rnd)
        pid = f"{rnd}:{self.robot_id}"
        offered = [r.task.id for r in self.kb.task_records("released")]
        if not offered:
            return
        self._starts.append(self.now())
        self._adapt_window()
        statuses = task_list(self.kb)
        everyone = self.kb.robot_ids()
        self.proc = {"pid": pid, "round": rnd, "reasons": reasons, "offered": offered,
                     "bids": {}, "replied": set(), "acks": set(), "exec_acks": set(),
                     "adopted": set(),
                     "tries": 0, "phase": "bidding", "t": self.now(), "prompted": prompted,
                     "expected": set(self._leaders() if self.decentralized else everyone)}
        self.kb.set_meta("open_process", {"pid": pid, "reasons": reasons})
        cfp = {"process": pid, "round": rnd, "auctioneer": self.robot_id, "tasks": offered,
               "statuses": statuses, "reply_to": self.endpoint, "window": self.window}
        self.emit("announcement", process=pid, round=rnd, tasks=offered, reasons=reasons)
        if self.decentralized:
            for leader in sorted(self.proc["expected"]):
                self.send(Performative.REQUEST, RELAY, {"kind": "cfp", "payload": cfp,
                                                        "reply_to": self.endpoint}, leader)
        else:
            self.send(Performative.CFP, CFP, cfp)
        p = self.proc
        # once more to those not heard from yet, late in the window (a lost CFP or bundle)
        self.after(self.window * (0.75 if self.decentralized else 0.5),
                   lambda: self._announce_again(p, cfp))
        self.proc["deadline"] = self.after(self.window, self._select)

    def _announce_again(self, p: dict[str, Any], cfp: dict[str, Any]) -> None:
        if self.proc is not p or p["phase"] != "bidding":
            return
        for r in sorted(p["expected"] - p["replied"], key=self.settings.rank):
            if self.decentralized:
                self.send(Performative.REQUEST, RELAY, {"kind": "cfp", "payload": cfp,
                                                        "reply_to": self.endpoint}, r)
            else:
                self.send(Performative.CFP, CFP, cfp, r)

    def _adapt_window(self) -> None:
        """Bids that came after their process's bidding closed show the network slower than
        the window: double it (up to `max_bid_window` times bid_timeout); without late bids
        it shrinks back by a fifth a process to bid_timeout."""
        base = self.settings.bid_timeout
        if self._late:
            self.window = min(self.window * 2.0, base * self.settings.max_bid_window)
            self.emit("bid_window", seconds=self.window)
        else:
            self.window = max(base, self.window * 0.8)
        self._late = False

    def _leaders(self) -> list[str]:
        return list(candidates(self))

    def _bid(self, msg: Message) -> None:
        p = self.proc
        pid = msg.content.get("process")
        if p is None or pid != p["pid"] or p["phase"] != "bidding":
            if pid in self._closed:
                self._late = True
            return
        bids = msg.content.get("bids", [])
        for bid in bids:
            p["bids"][str(bid["robot"])] = bid
            self._heard(str(bid["robot"]))
        who = msg.content.get("leader") or (bids[0]["robot"] if bids else None)
        if who is not None:
            p["replied"].add(str(who))
        if p["expected"] <= p["replied"]:
            self.cancel(p.get("deadline"))
            self._select()

    # ------------------------------------------------------------------ selection
    def _select(self) -> None:
        """Selection and award: allocate the released offered tasks among the bidders."""
        p = self._process_to_select()
        if p is None:
            return
        self._fuse_bid_statuses(p)
        released = [t for t in p["offered"] if self.kb.task_record(t).status == "released"]
        order = self.kb.robot_ids()
        missing = [r for r in order if r not in p["bids"]]
        now = self.now()
        self._learn_holders(p, missing)
        kept = self._kept_by_missing(p, missing, released, now)
        offered = [t for t in released if t not in kept]
        busy = {r for rs in kept.values() for r in rs}
        out = self.kb.out_of_service()          # an operator's request: offered nothing
        bidders = [r for r in order if r in p["bids"] and r not in busy and r not in out]
        rates = self._bid_table(p, bidders, offered)
        assignments, info = self._allocate_bids(p, bidders, offered, rates)
        keep_carriers(p["bids"], assignments, offered)
        assignments.update(kept)
        p["assignments"] = assignments
        # a bid lost on the way may be why a task stayed unallocated: ask again soon
        reachable = [r for r in missing if not self._silent(r, now)]
        p["retry_missing"] = bool(reachable and any(t not in assignments for t in offered))
        p["bidders"] = bidders + sorted(busy & set(p["bids"]))
        p["handover"] = releasers(self.kb, assignments, p["bids"])
        self._store_allocation(p, order, assignments, now)

        def report() -> None:
            self.emit("allocation", process=p["pid"], round=p["round"], reasons=p["reasons"],
                      tasks=offered, robots=bidders, rates=rates.tolist(),
                      assignments=assignments, missing=missing, kept=kept,
                      announced_at=p["t"], **info)
        self._award(p, assignments, report)

    def _process_to_select(self) -> dict[str, Any] | None:
        """The open process if its bidding is to close now (it moves to "award"), else None;
        an auctioneer that lost its role meanwhile aborts the process."""
        p = self.proc
        if p is None or p["phase"] != "bidding":
            return None
        p["phase"] = "award"
        self._closed.append(p["pid"])
        if self.kb.get_meta("coordinator") != self.robot_id:
            self.emit("process_aborted", process=p["pid"], reason="no longer auctioneer")
            self._close()
            return None
        return p

    def _fuse_bid_statuses(self, p: dict[str, Any]) -> None:
        """Merge the task statuses the bidders reported into the auctioneer's knowledge."""
        merged: dict[str, Any] = {}
        for bid in p["bids"].values():
            merged.update(bid.get("statuses", {}))
        if fuse_statuses(self, merged):
            # completions the auctioneer had missed: its task list may release tasks now
            self.local("tasks/fuse", {"statuses": merged, "evaluate": True}, to="task_list")

    def _learn_holders(self, p: dict[str, Any], missing: list[str]) -> None:
        """The holders of the offered tasks from the latest award any bidder knows, when it is
        later than the one this auctioneer knows (a new auctioneer that missed the last award
        of the old one): a missing robot's task must be known to be kept (or released)."""
        own = self.kb.get_meta("award_key")
        best = None
        for bid in p["bids"].values():
            key = bid.get("award_key")
            if key is not None and (best is None or tuple(key) > tuple(best["award_key"])):
                best = bid
        if best is None or (own is not None and tuple(best["award_key"]) <= tuple(own)):
            return
        held: dict[str, str] = best.get("held", {})
        teams: dict[str, list[str]] = {}
        for r, t in held.items():
            teams.setdefault(t, []).append(r)
        with self.kb.transaction():
            self.kb.set_holders(teams)
            self.kb.set_robot_tasks({r: held[r] for r in missing if r in held})

    def _kept_by_missing(self, p: dict[str, Any], missing: list[str], offered: list[str],
                         now: float) -> dict[str, list[str]]:
        """Offered tasks held by a robot whose bid is missing but which is not silent past the
        liveness timeout: it may only be out of touch, so its task stays, with those of its
        co-holders that are still on it (a bidder saying so, or another such missing robot)
        when they still make its team; a robot is kept on one task at most."""
        kept: dict[str, list[str]] = {}
        taken: set[str] = set()

        def still_on(h: str, t: str) -> bool:
            if h in p["bids"]:
                return bool(p["bids"][h].get("holding") == t)
            rec = self.kb.robot_record(h)
            return rec.task == t and not rec.failed and not rec.out_of_service \
                and not self._silent(h, now)
        for rid in missing:
            t = self.kb.robot_record(rid).task
            if not t or t not in offered or t in kept or rid in taken or not still_on(rid, t):
                continue
            holders = list(self.kb.task_record(t).holders or ())
            team = [h for h in holders if h not in taken and (h == rid or still_on(h, t))]
            if rid not in team:
                team.insert(0, rid)
            size = self.kb.task(t).robots.count
            if size is not None and len(team) < size:
                continue        # its team broke up: offered again, the old holders release it
            kept[t] = team if size is None else team[:size]
            taken.update(kept[t])
        return kept

    def _bid_table(self, p: dict[str, Any], bidders: list[str],
                   offered: list[str]) -> np.ndarray[Any, Any]:
        """The bidders x offered tasks rate matrix; a task a robot did not bid on is 0."""
        rates = np.zeros((len(bidders), len(offered)))
        for i, rid in enumerate(bidders):
            row = dict(zip(p["bids"][rid]["tasks"], p["bids"][rid]["rates"], strict=True))
            for j, t in enumerate(offered):
                rates[i, j] = float(row.get(t, 0.0))
        return rates

    def _allocate_bids(self, p: dict[str, Any], bidders: list[str], offered: list[str],
                       rates: np.ndarray[Any, Any]
                       ) -> tuple[dict[str, list[str]], dict[str, Any]]:
        """Rules I-VI on the bid table, from the robot states the bids carried."""
        robots = [Robot.model_validate(p["bids"][r]["robot_state"]) for r in bidders]
        tasks = [self.kb.task(t) for t in offered]
        if tasks and robots:
            carried = {r: str(p["bids"][r]["carrying"]) for r in bidders
                       if p["bids"][r].get("carrying")}
            return allocate(self.settings.mission, robots, tasks, rates, carried)
        return {}, {"solver": "none", "optimal": True, "objective": 0.0, "seconds": 0.0}

    def _store_allocation(self, p: dict[str, Any], order: list[str],
                          assignments: dict[str, list[str]], now: float) -> None:
        """Record the allocation, each bidder's or holder's new task and the task holders."""
        with self.kb.transaction():
            self.kb.store_allocation(p["pid"], now, "; ".join(p["reasons"]), assignments)
            for rid in order:
                held = next((t for t, rs in assignments.items() if rid in rs), None)
                if rid in p["bids"] or held is not None:
                    self.kb.update_robot(rid, task=held, set_task=True)
            self.kb.set_holders(assignments)

    def _award(self, p: dict[str, Any], assignments: dict[str, list[str]],
               report: Callable[[], None]) -> None:
        """Send the award and report the allocation, the award first when anyone awaits it."""
        p["award"] = {"process": p["pid"], "round": p["round"], "auctioneer": self.robot_id,
                      "assignments": assignments, "bidders": sorted(p["bids"]),
                      "reply_to": self.endpoint}
        if self._targets("award"):
            # the award goes out first: reporting the allocation (its whole rate table) costs
            # this process and the mission monitor CPU the team's award round should not wait on
            self._send_phase("award")
            report()
        else:
            report()    # nobody to tell: the process closes at once, after this event
            self._send_phase("award")

    def _heard(self, rid: str) -> None:
        """A bid or an acknowledgement from `rid`: it is alive now, whatever its poses did
        (liveness does not rest on the poses alone)."""
        if rid != self.robot_id:
            self.kb.update_robot(rid, seen_at=self.now())

    def _silent(self, rid: str, now: float) -> bool:
        """Gone by liveliness, or not heard from for `liveness_timeout`, counting from when
        this robot became the auctioneer at the earliest (poses go to the auctioneer only)."""
        if rid in self.gone:
            return True
        seen = self.kb.robot_record(rid).seen_at
        since = float(self.kb.get_meta("coordinator_since", 0.0))
        last = since if seen is None else max(seen, since)
        return now - last > self.settings.liveness_timeout

    # ------------------------------------------------------------------ award and execute
    def _targets(self, phase: str) -> set[str]:
        p = self.proc
        assert p is not None
        if self.decentralized:
            return set(self._leaders())
        if phase == "award":     # the old holders too: the award tells them to let go
            return set(p["bids"]) | {r for rs in p["handover"].values() for r in rs}
        return {r for t, rs in p["assignments"].items() if t not in p.get("held_back", ())
                for r in rs} & set(p["bids"])

    def _send_phase(self, phase: str, only: set[str] | None = None) -> None:
        p = self.proc
        assert p is not None
        p["phase"] = phase
        acks = p["acks"] if phase == "award" else p["exec_acks"]
        targets = self._targets(phase) - acks
        if only is not None:
            targets &= only
        if not targets:
            self._phase_done(phase)
            return
        content = p["award"] if phase == "award" else {
            "process": p["pid"], "reply_to": self.endpoint,
            "tasks": sorted(t for t in p["assignments"] if t not in p.get("held_back", ())),
            "unanimous": set(self.kb.robot_ids()) <= p["adopted"]}
        if self.decentralized:
            for leader in sorted(targets, key=self.settings.rank):
                self.send(Performative.REQUEST, RELAY, {"kind": phase, "payload": content,
                                                        "reply_to": self.endpoint}, leader)
        elif phase == "award" and p["tries"] == 0:
            self.send(Performative.ACCEPT, AWARD, content)
        else:
            perf = Performative.ACCEPT if phase == "award" else Performative.REQUEST
            for r in sorted(targets, key=self.settings.rank):
                self.send(perf, AWARD if phase == "award" else EXECUTE, content, r)
        p["tries"] += 1
        p["retry"] = self.after(self.settings.ack_timeout, lambda: self._retry(phase))

    def _retry(self, phase: str) -> None:
        p = self.proc
        if p is None or p["phase"] != phase:
            return
        if p["tries"] > self.settings.award_retries:
            acks = p["acks"] if phase == "award" else p["exec_acks"]
            self.emit("unacknowledged", process=p["pid"], phase=phase,
                      robots=sorted(self._targets(phase) - acks))
            self._phase_done(phase)
            return
        self._send_phase(phase)

    def _ack(self, msg: Message) -> None:
        p = self.proc
        c = msg.content
        if p is None or c.get("process") != p["pid"]:
            return
        phase = "execute" if c.get("execute") else "award"
        acks = p["acks"] if phase == "award" else p["exec_acks"]
        who = c.get("leader") or c.get("robot")
        acks.add(str(who))
        for r in c.get("robots", [who]):
            self._heard(str(r))
        if phase == "award":
            self._adopted(p, c, str(who))
        if c.get("statuses") and fuse_statuses(self, dict(c["statuses"])):
            self.local("tasks/fuse", {"statuses": c["statuses"], "evaluate": True},
                       to="task_list")
        if phase == p["phase"] and self._targets(phase) <= acks:
            self.cancel(p.get("retry"))
            self._phase_done(phase)

    def _released(self, p: dict[str, Any], robots: list[str]) -> None:
        """These robots adopted the award: an old holder has let its task go (the record now
        says what the award gave it)."""
        p["adopted"].update(robots)
        mine = {r: t for t, rs in p["assignments"].items() for r in rs}
        for old in p["handover"].values():
            for r in robots:
                if r in old:
                    old.remove(r)
                    self.kb.update_robot(r, task=mine.get(r), set_task=True)
        p["handover"] = {t: old for t, old in p["handover"].items() if old}

    def _adopted(self, p: dict[str, Any], c: dict[str, Any], who: str) -> None:
        """An acknowledgement of the award, a robot's or a leader's for its members (with what
        each holds now): those that hold what the award gives them have let go of the rest;
        the others (a later award, a carry finished first) contest what they hold."""
        if c.get("leader"):
            holding = dict(c.get("holding") or {})
            robots = [str(r) for r in c.get("robots", [])]
        else:
            holding, robots = {who: c.get("holding")}, [who]
        for r in robots:
            if not c.get("stale") and self._gives(p, r, holding.get(r)):
                self._released(p, [r])
            else:
                self._contested(p, r, holding.get(r))

    @staticmethod
    def _gives(p: dict[str, Any], robot: str, holding: Any) -> bool:
        """Does what `robot` says it holds now agree with this award (nothing said: yes)?"""
        return holding is None or robot in p["assignments"].get(str(holding), ())

    def _contested(self, p: dict[str, Any], robot: str, holding: Any) -> None:
        """`robot` follows a later award (another auctioneer's) under which it holds
        `holding`: if this award gives that task to others, they must wait for it."""
        team = p["assignments"].get(holding)
        if team is not None and robot not in team:
            old = p["handover"].setdefault(str(holding), [])
            if robot not in old:
                old.append(robot)

    def _hold_back(self, p: dict[str, Any]) -> None:
        """Tasks whose new team must not start yet: an old holder neither acknowledged the
        award (which told it to let go) nor is known dead (gone by liveliness, failed, or
        silent through every retry). Another process follows soon."""
        now = self.now()
        held = [t for t in p["assignments"] if self.kb.task_record(t).status == "completed"]
        for t, old in p["handover"].items():
            alive = [r for r in old if r not in self.gone
                     and not self.kb.robot_record(r).failed and not self._silent(r, now)]
            for r in set(old) - set(alive):   # known dead: it holds nothing any more
                self.kb.update_robot(r, task=None, set_task=True)
            if alive and t not in held:
                held.append(t)
        if held:
            p["held_back"] = held
            p["retry_missing"] = True
            self.emit("execute_withheld", process=p["pid"], tasks=held,
                      holders={t: p["handover"].get(t, []) for t in held})

    def _phase_done(self, phase: str) -> None:
        p = self.proc
        if p is None or p["phase"] != phase:
            return
        if phase == "award":
            self._hold_back(p)
            p["tries"] = 0
            p["phase"] = "execute"
            self._send_phase("execute")
            return
        self._close()

    def _close(self) -> None:
        p = self.proc
        self.proc = None
        self.kb.set_meta("open_process", None)
        if p is not None:
            self.emit("process_closed", process=p["pid"])
            if p.get("retry_missing"):
                self.after(2 * self.settings.bid_timeout,
                           lambda: self._queue(["missing bids: allocate again"]))
        if self.queue:
            self._queue([])


def unheld_released(kb: KnowledgeBase) -> list[str]:
    """The released tasks no robot holds, as far as this KB's robot list knows."""
    held = {t for _, t in kb.robot_holdings() if t}
    return [r.task.id for r in kb.task_records() if r.status == "released" and
            r.task.id not in held]


def keep_carriers(bids: dict[str, dict[str, Any]], assignments: dict[str, list[str]],
                  offered: list[str]) -> None:
    """A bidder carrying a task's target keeps that task: stopping would drop the target where
    nobody can do the task. When the allocation moved it, the carry goes back to it; a task
    that loses a member to this, or whose team it displaces, is left for the next process.

    >>> a = {"T1": ["R2"], "T2": ["R1", "R3"]}
    >>> keep_carriers({"R1": {"carrying": "T1"}, "R2": {}}, a, ["T1", "T2"])
    >>> a
    {'T1': ['R1']}
    """
    for rid, bid in bids.items():
        t = bid.get("carrying")
        if t not in offered or rid in assignments.get(t, ()):
            continue
        for other in [u for u, team in assignments.items() if rid in team]:
            del assignments[other]
        assignments[t] = [rid]


def releasers(kb: KnowledgeBase, assignments: dict[str, list[str]],
              bids: dict[str, dict[str, Any]]) -> dict[str, list[str]]:
    """For each task of an allocation, the robots that hold it and are not in its new team
    (what a bidder says it holds, else what the auctioneer's KB says): they must let it go
    before the new team starts."""
    out: dict[str, list[str]] = {}
    for rid, task in kb.robot_holdings():
        t = bids[rid].get("holding") if rid in bids else task
        if t in assignments and rid not in assignments[t]:
            out.setdefault(t, []).append(rid)
    return out


class TeamLeaderAgent(Agent):
    """A decentralized team leader's relay: announcements, bids, awards for its team."""

    name = "team_leader"
    agency = AgencyKind.DECISION
    thesis_names = ("coordination (team leader, Figs. 7.4-7.5)",)

    def setup(self) -> None:
        self.jobs: dict[str, dict[str, Any]] = {}
        self.on(RELAY, self._relay, [Performative.REQUEST])
        self.on(BID, self._bid, [Performative.PROPOSE])
        self.on(ACK, self._ack, [Performative.AGREE])

    def members(self) -> list[str]:
        team = self.settings.team_of(self.robot_id)
        return list(self.settings.system.teams.get(team, ())) if team else [self.robot_id]

    def _relay(self, msg: Message) -> None:
        c = msg.content
        kind = str(c["kind"])
        payload = dict(c["payload"])
        pid = str(payload["process"])
        key = f"{pid}/{kind}"
        if key in self.jobs:
            job = self.jobs[key]
            if job.get("done"):
                self._reply(job)   # the auctioneer missed our answer: answer again
            return
        payload["reply_to"] = self.endpoint
        job = {"kind": kind, "pid": pid, "payload": payload, "to": str(c["reply_to"]),
               "got": {}, "tries": 0, "done": False}
        self.jobs[key] = job
        if kind == "cfp":
            window = float(payload.get("window", self.settings.bid_timeout))
            self._call(job)
            self.after(window * 0.3, lambda: self._call(job))   # to those not in yet
            job["timer"] = self.after(window * 0.6, lambda: self._reply(job))
        else:
            self._push(job)

    def _call(self, job: dict[str, Any]) -> None:
        """The CFP to the members whose bids are not in (all of them, the first time)."""
        if job["done"]:
            return
        for r in self.members():
            if r not in job["got"]:
                self.send(Performative.CFP, CFP, job["payload"] | {"relayed_by": self.robot_id},
                          r)

    def _push(self, job: dict[str, Any]) -> None:
        kind = job["kind"]
        targets = self._targets(job) - set(job["got"])
        if not targets or job["tries"] > self.settings.award_retries // 2:
            self._reply(job)
            return
        perf = Performative.ACCEPT if kind == "award" else Performative.REQUEST
        topic = AWARD if kind == "award" else EXECUTE
        for r in sorted(targets, key=self.settings.rank):
            self.send(perf, topic, job["payload"], r)
        job["tries"] += 1
        job["timer"] = self.after(self.settings.ack_timeout * 0.5, lambda: self._push(job))

    def _targets(self, job: dict[str, Any]) -> set[str]:
        members = set(self.members())
        if job["kind"] == "award":
            return members
        assigned = {r for rs in job["payload"].get("assignments", {}).values() for r in rs}
        award = self.jobs.get(f"{job['pid']}/award")
        if award is not None:
            go = job["payload"].get("tasks")       # the tasks whose teams may start
            assigned = {r for t, rs in award["payload"]["assignments"].items()
                        if go is None or t in go for r in rs}
        return members & assigned

    def _bid(self, msg: Message) -> None:
        job = self.jobs.get(f"{msg.content.get('process')}/cfp")
        if job is None or job["done"]:
            return
        for bid in msg.content.get("bids", []):
            job["got"][str(bid["robot"])] = bid
        if set(self.members()) <= set(job["got"]):
            self.cancel(job.get("timer"))
            self._reply(job)

    def _ack(self, msg: Message) -> None:
        c = msg.content
        kind = "execute" if c.get("execute") else "award"
        job = self.jobs.get(f"{c.get('process')}/{kind}")
        if job is None or job["done"] or c.get("leader"):
            return
        job["got"][str(c["robot"])] = True
        job.setdefault("statuses", {}).update(c.get("statuses") or {})
        job.setdefault("holding", {})[str(c["robot"])] = c.get("holding")
        if self._targets(job) <= set(job["got"]):
            self.cancel(job.get("timer"))
            self._reply(job)

    def _reply(self, job: dict[str, Any]) -> None:
        job["done"] = True
        if job["kind"] == "cfp":
            self.send(Performative.PROPOSE, BID, {"process": job["pid"], "leader": self.robot_id,
                                                  "bids": list(job["got"].values())}, job["to"])
        else:
            self.send(Performative.AGREE, ACK, {"process": job["pid"], "leader": self.robot_id,
                                                "robots": sorted(job["got"]),
                                                "execute": job["kind"] == "execute",
                                                "statuses": job.get("statuses", {}),
                                                "holding": job.get("holding", {})},
                      job["to"])
