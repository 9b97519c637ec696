"""A live operator: join a running team with its key as node ``operator`` and send requests.

`Operator` opens a `LiveRuntime` of its own (the team key, the mission's key expressions; the
team's epoch is adopted from the running processes), puts a `RequestSender` on its loop, waits
(bounded) until it sees the team's robots, and sends requests, each until every alive robot has
acknowledged it or the wait is over. `send_request` is what `bnmrta request` does with it.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from bnmrta.core.domain import Mission, Request
from bnmrta.errors import InputError
from bnmrta.mission.protocol import mission_key
from bnmrta.mission.requests import Ack, RequestSender, check_request
from bnmrta.mission.session import load_live_mission, team_key, transport
from bnmrta.runtime.live import LiveRuntime, TransportConfig
from bnmrta.topics import OPERATOR_NODE


@dataclass(frozen=True)
class Delivery:
    """What became of one request: who acknowledged it and how, who did not."""

    request: Request
    acks: dict[str, Ack]
    missing: tuple[str, ...]
    #: the robots the operator saw alive when it sent the request
    alive: tuple[str, ...]

    @property
    def complete(self) -> bool:
        """Every robot alive acknowledged (a refusal is an acknowledgement too)."""
        return bool(self.alive) and not self.missing

    def refused(self) -> dict[str, Ack]:
        return {r: a for r, a in self.acks.items() if a.status == "refused"}

    def unknown_everywhere(self) -> bool:
        """Every robot that answered deferred it: none knows the task it names."""
        return bool(self.acks) and all(a.status == "deferred" for a in self.acks.values())


class Operator:
    """One operator process on a live team (see the module docstring)."""

    def __init__(self, mission: Mission, key: bytes, *, name: str = "cli",
                 transport: TransportConfig | None = None, speed: float = 1.0) -> None:
        self.mission = mission
        self.rt = LiveRuntime(mission_key(mission), OPERATOR_NODE, key, transport=transport,
                              speed=speed)
        self.name = name
        self.sender: RequestSender | None = None

    def __enter__(self) -> Operator:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def join(self, timeout: float, settle: float = 0.5) -> set[str]:
        """Open the session and wait up to `timeout` wall seconds until a robot of the team is
        seen, then up to `settle` seconds more for the others; the robots seen."""
        self.rt.start()
        sender = self.sender = self.rt.run_sync(
            lambda: RequestSender(self.rt, self.mission, self.name))
        team = set(sender.robots)
        deadline = time.monotonic() + timeout
        while not self.rt.run_sync(sender.seen) and time.monotonic() < deadline:
            time.sleep(0.02)
        settled = min(deadline, time.monotonic() + settle)
        while self.rt.run_sync(sender.seen) != team and time.monotonic() < settled:
            time.sleep(0.02)
        return self.rt.run_sync(sender.seen)

    def send(self, request: Request, timeout: float) -> Delivery:
        """Send `request` and wait up to `timeout` wall seconds for the acknowledgements."""
        sender = self.sender
        if sender is None:
            raise RuntimeError("join the team first")
        alive = self.rt.run_sync(sender.alive)
        rid = self.rt.run_sync(lambda: sender.submit(request))
        deadline = time.monotonic() + timeout
        while not self.rt.run_sync(lambda: sender.finished(rid)) and \
                time.monotonic() < deadline:
            time.sleep(0.02)

        def result() -> Delivery:
            return Delivery(request, sender.acks(rid), tuple(sorted(sender.outstanding(rid))),
                            tuple(sorted(alive | sender.alive())))
        return self.rt.run_sync(result)

    def close(self) -> None:
        if self.sender is not None and not self.rt.wait(0.0):
            sender = self.sender
            with contextlib.suppress(TimeoutError):
                self.rt.run_sync(sender.close, timeout=1.0)
        self.rt.close(timeout=3.0)


def send_request(mission_path: str | Path, request: Request, *,
                 connect: Sequence[str] | None = None, key_file: str | Path | None = None,
                 zenoh_config: str | Path | None = None, mode: str | None = None,
                 name: str = "cli", speed: float = 1.0, timeout: float = 10.0) -> Delivery:
    """Join the running team of `mission_path`, send `request` (checked against the mission
    first: `InputError` naming the field), and wait up to `timeout` wall seconds for the
    robots' acknowledgements."""
    mission = load_live_mission(mission_path)
    check_request(request, mission, None, "request")
    key = team_key(key_file)
    if timeout <= 0:
        raise InputError("--timeout", None, "must be positive (wall seconds)")
    with Operator(mission, key, name=name, transport=transport(None, connect, zenoh_config, mode),
                  speed=speed) as op:
        started = time.monotonic()
        op.join(timeout)
        return op.send(request, max(0.5, timeout - (time.monotonic() - started)))
