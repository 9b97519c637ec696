"""`bnmrta request`: one run-time request to a running live team, as node ``operator``.

The request is JSON on the command line or `@FILE` (YAML or JSON); it is checked against the
mission before anything is sent (a bad field: one line, exit 2). The robots' acknowledgements
decide the exit code: 0 when every robot alive acknowledged, 1 when some did not within
`--timeout`, 2 when a robot refused the request (one line naming the field) or when no robot
knows the task it names.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from rich.console import Console

from bnmrta.core.domain import CancelTask, Request, SetPriority
from bnmrta.errors import InputError
from bnmrta.io.files import read_document
from bnmrta.mission.operator import Delivery, send_request
from bnmrta.mission.requests import parse_request, parse_request_text


def read_request(arg: str) -> Request:
    """A request from JSON text, or from the file `@PATH` (YAML or JSON)."""
    if arg.startswith("@"):
        path = Path(arg[1:])
        return parse_request(read_document(path), str(path))
    return parse_request_text(arg, "request")


def request_command(mission_path: str | Path, request: str, *,
                    connect: Sequence[str] | None = None, key_file: str | Path | None = None,
                    zenoh_config: str | Path | None = None, mode: str | None = None,
                    name: str = "cli", speed: float = 1.0, timeout: float = 10.0,
                    out: Console | None = None) -> int:
    """`bnmrta request`: 0 when every alive robot acknowledged, 1 otherwise; InputError (exit
    2) on a bad request or one the team refused."""
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr,
                        format="%(name)s %(levelname)s %(message)s")
    req = read_request(request)
    delivery = send_request(mission_path, req, connect=connect, key_file=key_file,
                            zenoh_config=zenoh_config, mode=mode, name=name, speed=speed,
                            timeout=timeout)
    return report(delivery, timeout, out or Console(highlight=False))


def report(d: Delivery, timeout: float, out: Console) -> int:
    """Print what became of the request; its exit code."""
    req = d.request
    refused = d.refused()
    if refused:
        first = next(iter(refused.values()))
        raise InputError("request", first.field,
                         f"{first.message} (refused by {', '.join(sorted(refused))})")
    if isinstance(req, CancelTask | SetPriority) and d.unknown_everywhere() and d.complete:
        raise InputError("request", "task", f"no robot knows task {req.task!r}")
    statuses = sorted({a.status for a in d.acks.values()})
    if d.complete:
        out.print(f"{req.id}: {req.op} acknowledged by {', '.join(sorted(d.acks))} "
                  f"({', '.join(statuses)})", markup=False)
        return 0
    if not d.acks:
        out.print(f"{req.id}: no robot of the team answered within {timeout:g} s",
                  markup=False, style="red")
        return 1
    out.print(f"{req.id}: {req.op} acknowledged by {', '.join(sorted(d.acks))}; not by "
              f"{', '.join(d.missing)} within {timeout:g} s", markup=False, style="red")
    return 1
