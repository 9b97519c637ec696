"""The console's HTTP server: uvicorn on its own thread, bound to loopback unless told.

`ConsoleServer(app, host, port).start()` returns once the socket listens (port 0 picks a free
one, `url` tells which) and `stop()` ends it; the run it watches goes on in its own thread.
"""

from __future__ import annotations

import ipaddress
import logging
import socket
import threading
import time
from types import TracebackType

import uvicorn
from fastapi import FastAPI

from bnmrta.errors import InputError

log = logging.getLogger("bnmrta.serve")

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765


def check_port(port: int) -> int:
    if not 0 <= port <= 65535:
        raise InputError("--port", None, f"{port}: use 0 (any free port) to 65535")
    return port


class ConsoleServer:
    """uvicorn serving `app` on a daemon thread."""

    def __init__(self, app: FastAPI, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT) -> None:
        self.host, self.port = host, check_port(port)
        cfg = uvicorn.Config(app, host=host, port=port, log_level="warning", lifespan="off",
                             ws="websockets-sansio", access_log=False)
        self._server = uvicorn.Server(cfg)
        # (uvicorn installs no signal handler off the main thread: the command keeps its own)
        self._sock: socket.socket | None = None
        self._thread = threading.Thread(target=self._serve, name="bnmrta-console", daemon=True)

    def _bind(self) -> socket.socket:
        """The listening socket, bound here so that a taken port is one clear error."""
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.host, self.port))
        except OSError as e:
            sock.close()
            raise InputError("--port", None, f"cannot listen on {self.host}:{self.port}: "
                                             f"{e.strerror}") from None
        sock.listen(128)
        sock.set_inheritable(True)
        return sock

    def _serve(self) -> None:
        assert self._sock is not None
        self._server.run(sockets=[self._sock])

    @property
    def url(self) -> str:
        host = self.host
        try:
            if ipaddress.ip_address(host).version == 6:
                host = f"[{host}]"
        except ValueError:
            pass
        return f"http://{host}:{self.port}"

    def start(self, timeout: float = 15.0) -> ConsoleServer:
        """Start listening; InputError when the address cannot be bound."""
        self._sock = self._bind()
        self.port = int(self._sock.getsockname()[1])
        self._thread.start()
        deadline = time.monotonic() + timeout
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                raise TimeoutError(f"the console did not start within {timeout:g} s")
            time.sleep(0.02)
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self._server.should_exit = True
        if self._thread.is_alive():
            self._thread.join(timeout)
        if self._sock is not None:
            self._sock.close()

    def __enter__(self) -> ConsoleServer:
        return self.start()

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()
