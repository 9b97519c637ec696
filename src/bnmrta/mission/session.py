"""Opening a live process: its mission file, team key, zenoh transport and signal handling.

Shared by the robot, world and router processes so each turns bad options into the same
one-line `InputError`.
"""

from __future__ import annotations

import signal
import threading
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, cast

from bnmrta.core.domain import Mission
from bnmrta.errors import InputError
from bnmrta.io.mission_file import load_mission
from bnmrta.runtime.live import TransportConfig
from bnmrta.runtime.wire import KEY_ENV, WireError, load_team_key

MODES = ("peer", "client")


def load_live_mission(path: str | Path) -> Mission:
    """The mission file, without the thesis-as-run warning (a team prints it once, not 51
    times)."""
    p = Path(path)
    if not p.exists():
        raise InputError(str(p), None, "no such mission file")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*thesis-as-run.*")
        return load_mission(p)


def team_key(key_file: str | Path | None) -> bytes:
    """The team key from `key_file`, else from the environment."""
    try:
        return load_team_key(key_file)
    except WireError as e:
        raise InputError(str(key_file) if key_file else KEY_ENV, None, str(e)) from None


def transport(listen: Sequence[str] | None, connect: Sequence[str] | None,
              zenoh_config: str | Path | None, mode: str | None = None) -> TransportConfig:
    """The zenoh transport of a process; `client` mode needs a router to connect to."""
    if mode not in (None, *MODES):
        raise InputError("--mode", None, f"{mode!r}: use peer or client")
    if mode == "client" and not connect and zenoh_config is None:
        raise InputError("--mode", None, "client needs --connect (the router's endpoint)")
    return TransportConfig(listen=list(listen) if listen else None,
                           connect=list(connect) if connect else None,
                           zenoh_config=zenoh_config, mode=cast(Any, mode))


def on_signals(action: Callable[[], None]) -> None:
    """SIGTERM and SIGINT call `action` (when called from the main thread)."""
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: action())
