"""Run-time requests from the console to the team: validated, then sent by one `RequestSender`.

The console signs nothing itself. A request a page or a client posted is parsed
(`parse_request`) and checked against the mission and the tasks added so far
(`check_request`); only then is it handed to the run's loop thread (`call_soon`), where the
sender publishes it to the robots (signed by the live runtime with the team key, as every team
message is) and retries it until each alive robot has acknowledged it. Bad input is the
`InputError` of those functions: one line naming the field.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from bnmrta.core.domain import AddTask, Mission, Request
from bnmrta.mission.requests import RequestSender, check_request, parse_request
from bnmrta.runtime.base import Runtime

#: the sender's name: its endpoint is ``operator/console``
SENDER = "console"

EventSink = Callable[[str, dict[str, Any]], None]
Soon = Callable[[Callable[[], None]], None]


class TeamDispatch:
    """A console's requests to one running team (module docstring).

    Build it on the run's loop thread (the sender subscribes to the acknowledgements there).
    `known_tasks()` lists the task ids the console has seen added; `emit` receives the
    sender's events (`request_sent`, `request_done`) for the mission's monitor.
    """

    def __init__(self, runtime: Runtime, soon: Soon, mission: Mission,
                 known_tasks: Callable[[], set[str]], emit: EventSink | None = None,
                 name: str = SENDER) -> None:
        self.mission = mission
        self.soon = soon
        self.known_tasks = known_tasks
        self.sender = RequestSender(runtime, mission, name, emit=emit)
        self._added: set[str] = set()

    def submit(self, doc: dict[str, Any], source: str) -> dict[str, Any]:
        """Validate `doc` (InputError naming the field) and send it; its JSON form."""
        request = parse_request(doc, source)
        known = self.known_tasks() | self._added
        check_request(request, self.mission, known, source)
        if isinstance(request, AddTask):
            self._added.add(request.task.id)
        self.soon(lambda: self._send(request))
        out: dict[str, Any] = request.model_dump(mode="json", exclude={"at"})
        return out

    def _send(self, request: Request) -> None:
        self.sender.submit(request)
