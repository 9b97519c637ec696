"""Run-time requests: tasks added, cancelled or re-prioritised, robots out of and back in service.

An operator (the `bnmrta request` command, the web console, or a mission file's `requests:`
scheduled by the simulated runner and the live world) changes a running mission with one of five
requests, told apart by their `op` (the models are `bnmrta.core.domain`'s, so a mission file
validates them too):

- `add_task`: a full task, with the fields and validation of a mission file's; `release: start`
  (the default) means released when received;
- `cancel_task` (`task`): never completed after this; its holders stop;
- `set_priority` (`task`, `priority`): Rule VI uses it from the next MRTA process on;
- `robot_out` / `robot_in` (`robot`): the robot drops its task and is offered none until it is
  returned.

`parse_request` reads one from its JSON form (bad fields: `InputError` naming the source and the
field); `check_request` validates it against the mission and the tasks added so far (unknown
task or robot, a task id that exists). `RequestSender` publishes it as a team message from
endpoint ``operator/<name>`` on `topics.OPS_REQUEST` and retries it to every robot that is alive
and has not acknowledged it (`topics.OPS_ACK`), a bounded number of times: it survives message
loss like every other exchange. The robots' side is `bnmrta.agents.information.RequestAgent`.

>>> from bnmrta.io.mission_file import load_mission
>>> m = load_mission("missions/ch8_distributed.yaml")
>>> req = parse_request({"op": "set_priority", "task": "T2", "priority": "high"}, "console")
>>> check_request(req, m, None, "console").priority
<Priority.HIGH: 'high'>
"""

from __future__ import annotations

import json
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from typing import Any

from pydantic import ValidationError

from bnmrta.core.domain import (
    REQUEST_OPS,
    AddTask,
    CancelTask,
    Mission,
    Request,
    RobotIn,
    RobotOut,
    SetPriority,
    new_request_id,
    request_problem,
    validate_request,
)
from bnmrta.errors import InputError
from bnmrta.runtime.base import Clock, Message, Performative, Runtime, TimerHandle, node_of
from bnmrta.topics import LIVELINESS, OPERATOR_NODE, OPS_ACK, OPS_REQUEST

__all__ = ["ACK_STATUSES", "REQUEST_OPS", "SCHEDULED", "Ack", "AddTask", "CancelTask",
           "Request", "RequestSender", "RobotIn", "RobotOut", "SetPriority", "check_request",
           "new_request_id", "parse_request", "parse_request_text", "schedule_requests"]

#: the sender name of a mission file's scheduled requests (endpoint ``operator/scheduled``)
SCHEDULED = "scheduled"

#: what a robot answers to a request: taken in (`applied`; also when the task it adds reached
#: the robot first in a peer's task list), already taken in (`duplicate`),
#: kept until the task it names is known to the robot (`deferred`), or `refused` (a field and
#: the reason)
ACK_STATUSES = ("applied", "duplicate", "deferred", "refused")


def parse_request(doc: Any, source: str) -> Request:
    """A request from its JSON form; `InputError(source, field, message)` when it is not one.
    An absent `id` is generated; `at` belongs to mission files only.

    >>> parse_request({"op": "robot_out", "robot": "R2", "id": "out-2"}, "console")
    RobotOut(id='out-2', at=None, op='robot_out', robot='R2')
    >>> parse_request({"op": "cancel"}, "console")
    Traceback (most recent call last):
    ...
    bnmrta.errors.InputError: console: op: 'cancel' is not a request; use add_task, \
cancel_task, set_priority, robot_out or robot_in
    """
    if not isinstance(doc, dict):
        raise InputError(source, None, "a request must be a mapping with an 'op'")
    ops = ", ".join(REQUEST_OPS[:-1]) + f" or {REQUEST_OPS[-1]}"
    if "op" not in doc:
        raise InputError(source, "op", f"missing; use {ops}")
    if doc["op"] not in REQUEST_OPS:
        raise InputError(source, "op", f"{doc['op']!r} is not a request; use {ops}")
    if doc.get("at") is not None:
        raise InputError(source, "at", "only a mission file's requests are scheduled; send "
                                       "the request when it is due")
    try:
        return validate_request(doc)
    except ValidationError as e:
        err = e.errors()[0]
        loc = [p for p in err["loc"] if p not in REQUEST_OPS]
        where = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc).lstrip(".")
        raise InputError(source, where or None,
                         err["msg"].removeprefix("Value error, ")) from None


def parse_request_text(text: str, source: str) -> Request:
    """A request from JSON text (what a command line or an HTTP body carries).

    >>> parse_request_text('{"op": "cancel_task", "task": "T2", "id": "c2"}', "cli").task
    'T2'
    """
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(source, f"line {e.lineno}", f"invalid JSON: {e.msg}") from None
    return parse_request(doc, source)


def check_request(request: Request, mission: Mission, known_tasks: Collection[str] | None,
                  source: str) -> Request:
    """`request` if it is valid against the mission and `known_tasks` (the ids of the tasks
    added at run time so far), else `InputError` naming the source and the field.

    `known_tasks` None: the caller does not know what was added at run time (a command-line
    operator); a cancel or priority change naming a task outside the mission is then left for
    the robots to judge (their acknowledgements say whether any knows it).

    >>> from bnmrta.io.mission_file import load_mission
    >>> m = load_mission("missions/ch8_distributed.yaml")
    >>> check_request(CancelTask(task="T9"), m, {"T8"}, "console")
    Traceback (most recent call last):
    ...
    bnmrta.errors.InputError: console: task: no task 'T9' in mission 'ch8-distributed' or \
added to it
    """
    problem = request_problem(request, mission, known_tasks)
    if problem is not None:
        raise InputError(source, problem[0], problem[1])
    return request


@dataclass(frozen=True)
class Ack:
    """One robot's answer to a request (`status` one of `ACK_STATUSES`)."""

    robot: str
    status: str
    field: str | None = None
    message: str = ""
    t: float = 0.0


@dataclass
class _Outgoing:
    request: Request
    content: dict[str, Any]
    tries: int = 0
    acks: dict[str, Ack] = field(default_factory=dict)
    timer: TimerHandle | None = None
    done: bool = False
    on_done: Callable[[str], None] | None = None


EventSink = Callable[[str, dict[str, Any]], None]


class RequestSender:
    """Sends requests to the team from endpoint ``operator/<name>`` until every robot that is
    alive has acknowledged each (or `tries` sends are spent, `retry` mission seconds apart).

    Call it on the runtime's loop thread: in simulation from a scheduled callback, live through
    `LiveRuntime.call_soon` / `run_sync`. Robots count as alive unless the runtime's presence
    (liveliness) says otherwise: once it has reported any robot of the mission, only those it
    reports alive. `emit` receives the sender's events (`request_sent`, `request_done`) for a
    mission's monitor.

    >>> from bnmrta.io.mission_file import load_mission
    >>> from bnmrta.runtime.sim import SimRuntime
    >>> m = load_mission("missions/ch8_distributed.yaml")
    >>> rt = SimRuntime()
    >>> sender = RequestSender(rt, m, "doc")
    >>> rid = sender.submit(RobotOut(robot="R2", id="out-2"))
    >>> rt.run(until=30.0)   # no robot runs here: nobody answers
    30.0
    >>> sender.finished(rid), sender.acknowledged(rid), sender.tries(rid)
    (True, set(), 20)
    """

    def __init__(self, runtime: Runtime, mission: Mission, name: str = "console", *,
                 retry: float = 0.5, tries: int = 20, emit: EventSink | None = None) -> None:
        if tries < 1 or retry <= 0:
            raise ValueError("a sender needs at least one try and a positive retry period")
        self.runtime = runtime
        self.mission = mission
        self.endpoint = f"{OPERATOR_NODE}/{name}"
        self.retry = retry
        self.max_tries = tries
        self.emit = emit
        self.robots = tuple(r.id for r in mission.robots)
        self._present: set[str] | None = None   # None: no presence information yet
        self._out: dict[str, _Outgoing] = {}
        runtime.subscribe(self.endpoint, OPS_ACK, self._on_ack)
        runtime.subscribe(self.endpoint, LIVELINESS, self._on_presence)

    # ------------------------------------------------------------------ what it knows
    def alive(self) -> set[str]:
        """The robots a request waits for."""
        if self._present is None:
            return set(self.robots)
        return self._present & set(self.robots)

    def seen(self) -> set[str]:
        """The robots the runtime's presence reported alive (none without presence)."""
        return set() if self._present is None else self._present & set(self.robots)

    def acks(self, request_id: str) -> dict[str, Ack]:
        """Every robot's acknowledgement of a request so far (the first of each robot)."""
        return dict(self._out[request_id].acks)

    def acknowledged(self, request_id: str) -> set[str]:
        """The robots that acknowledged the request."""
        return set(self._out[request_id].acks)

    def outstanding(self, request_id: str) -> set[str]:
        """Alive robots that have not acknowledged the request yet."""
        return self.alive() - set(self._out[request_id].acks)

    def finished(self, request_id: str) -> bool:
        """Every alive robot acknowledged, or the tries are spent."""
        return self._out[request_id].done

    def tries(self, request_id: str) -> int:
        return self._out[request_id].tries

    def requests(self) -> list[Request]:
        """Every request submitted, in order."""
        return [o.request for o in self._out.values()]

    # ------------------------------------------------------------------ sending
    def submit(self, request: Request, on_done: Callable[[str], None] | None = None) -> str:
        """Send `request` to every robot (again, if it was sent before and has finished);
        returns its id. `on_done(id)` is called once it finished."""
        out = self._out.get(request.id)
        if out is not None and not out.done:
            return request.id
        content = {"request": request.model_dump(mode="json", exclude={"at"}),
                   "issued": self.runtime.now(), "reply_to": self.endpoint}
        out = self._out[request.id] = _Outgoing(request, content, on_done=on_done)
        self._emit("request_sent", request=request.id, op=request.op,
                   spec=content["request"])
        self._send(out, None)
        return request.id

    def _send(self, out: _Outgoing, to: Collection[str] | None) -> None:
        out.tries += 1
        targets: list[str | None] = [None] if to is None else [*sorted(to)]
        for node in targets:
            self.runtime.publish(Message(Performative.REQUEST, self.endpoint, OPS_REQUEST,
                                         out.content, receiver=node))
        out.timer = self.runtime.call_later(self.retry, lambda: self._retry(out))

    def _retry(self, out: _Outgoing) -> None:
        out.timer = None
        if out.done:
            return
        missing = self.alive() - set(out.acks)
        if not missing or out.tries >= self.max_tries:
            self._finish(out)
            return
        self._send(out, missing)

    def _finish(self, out: _Outgoing) -> None:
        if out.done:
            return
        out.done = True
        if out.timer is not None:
            out.timer.cancel()
            out.timer = None
        self._emit("request_done", request=out.request.id, op=out.request.op,
                   acknowledged=sorted(out.acks), missing=sorted(self.alive() - set(out.acks)),
                   refused=sorted(r for r, a in out.acks.items() if a.status == "refused"))
        if out.on_done is not None:
            out.on_done(out.request.id)

    def _on_ack(self, msg: Message) -> None:
        c = msg.content
        out = self._out.get(str(c.get("request")))
        robot = str(c.get("robot", node_of(msg.sender)))
        if out is None or robot not in self.robots or robot in out.acks:
            return
        status = str(c.get("status", "applied"))
        out.acks[robot] = Ack(robot, status if status in ACK_STATUSES else "applied",
                              c.get("field"), str(c.get("message", "")), self.runtime.now())
        if not out.done and self.alive() <= set(out.acks):
            self._finish(out)

    def _on_presence(self, msg: Message) -> None:
        node, alive = str(msg.content.get("node")), bool(msg.content.get("alive"))
        if node not in self.robots:
            return
        if self._present is None:
            self._present = set()
        if alive:
            self._present.add(node)
            return
        self._present.discard(node)
        for out in list(self._out.values()):   # nobody left to wait for?
            if not out.done and self.alive() <= set(out.acks):
                self._finish(out)

    def close(self) -> None:
        """Stop retrying and stop listening."""
        for out in self._out.values():
            if out.timer is not None:
                out.timer.cancel()
                out.timer = None
        self.runtime.unsubscribe(self.endpoint)

    def _emit(self, kind: str, **data: Any) -> None:
        if self.emit is not None:
            self.emit(kind, {"t": self.runtime.now(), "sender": self.endpoint, **data})


def schedule_requests(sender: RequestSender, requests: Collection[Request],
                      clock: Clock) -> None:
    """Submit each of a mission file's scheduled requests at its time `at` on `clock`: the
    simulated runner and the live world both send them this way.

    >>> from bnmrta.io.mission_file import load_mission
    >>> from bnmrta.runtime.sim import SimRuntime
    >>> m = load_mission("missions/ch8_distributed.yaml")
    >>> rt = SimRuntime()
    >>> sender = RequestSender(rt, m, SCHEDULED)
    >>> schedule_requests(sender, [RobotOut(robot="R2", at=3.0, id="o2")], rt)
    >>> rt.run(until=2.9), sender.requests()
    (2.9, [])
    >>> rt.run(until=3.1), [r.id for r in sender.requests()]
    (3.1, ['o2'])
    """
    for req in requests:
        def due(req: Request = req) -> None:
            sender.submit(req)
        clock.call_later(float(req.at or 0.0) - clock.now(), due)
