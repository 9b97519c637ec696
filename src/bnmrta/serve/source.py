"""What a console serves: one interface over a simulated run, a live team and a report.

The web application (`bnmrta.serve.app`) reads a `Source` and hands it the run-time requests;
it never knows which kind of run it serves. `HubSource` is the source of every running mission
(simulated, live in the world process, or joined from another process): a `ViewHub` fed frame
by frame, and a `Dispatch` that takes validated requests to the team. A finished report is
`bnmrta.serve.replay.ReplaySource`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from bnmrta.core.domain import Mission
from bnmrta.serve.hub import ViewHub

#: the kinds of run a console serves
MODES = ("simulation", "live", "join", "replay")


class NotAccepting(Exception):
    """The source takes no requests (a finished report, a mission that is over)."""


class Dispatch(Protocol):
    """Takes a run-time request (the JSON a page or a client posted) to the team; raises
    `bnmrta.errors.InputError` naming the field when it is not a valid request."""

    def submit(self, doc: dict[str, Any], source: str) -> dict[str, Any]: ...


class Source(Protocol):
    """What the web application reads and writes."""

    @property
    def mode(self) -> str: ...

    @property
    def mission(self) -> Mission: ...

    def snapshot(self, at: float | None = None) -> dict[str, Any]: ...

    def part(self, name: str, at: float | None = None) -> list[dict[str, Any]]: ...

    def delta(self, since: int) -> dict[str, Any]: ...

    def rev(self) -> int: ...

    def listen(self, notify: Callable[[], None]) -> Callable[[], None]: ...

    def submit(self, doc: dict[str, Any], source: str) -> dict[str, Any]: ...


@dataclass
class HubSource:
    """A running mission: its view, and where requests go (None: it takes none)."""

    mode: str
    hub: ViewHub
    dispatch: Dispatch | None = None

    @property
    def mission(self) -> Mission:
        return self.hub.mission

    def snapshot(self, at: float | None = None) -> dict[str, Any]:
        snap = self.hub.snapshot()
        snap["mode"] = self.mode
        return snap

    def part(self, name: str, at: float | None = None) -> list[dict[str, Any]]:
        return self.hub.part(name)

    def delta(self, since: int) -> dict[str, Any]:
        return self.hub.delta(since)

    def rev(self) -> int:
        return self.hub.rev()

    def listen(self, notify: Callable[[], None]) -> Callable[[], None]:
        return self.hub.listen(notify)

    def submit(self, doc: dict[str, Any], source: str) -> dict[str, Any]:
        if self.dispatch is None:
            raise NotAccepting(f"this {self.mode} console takes no requests")
        if self.hub.view.over:
            raise NotAccepting("the mission is over")
        return self.dispatch.submit(doc, source)
