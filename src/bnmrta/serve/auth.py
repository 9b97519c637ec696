"""The console's bearer token: who may change a mission through it.

Reading is open on the local machine; every request that changes the mission needs
`Authorization: Bearer TOKEN`. The token is generated per run (and printed), or read from a
file (`--token-file`, at least 16 characters, stripped), and compared in constant time. A
console bound beyond loopback asks remote readers for the token too.

>>> t = new_token()
>>> len(t) >= 32 and token_matches(t, t) and not token_matches(t, t + "x")
True
"""

from __future__ import annotations

import hmac
import ipaddress
import os
import secrets
import stat
import warnings
from pathlib import Path

from bnmrta.errors import InputError

MIN_TOKEN = 16
#: where `bnmrta launch --serve` hands the token to the world process (never on a command line)
TOKEN_ENV = "BNMRTA_CONSOLE_TOKEN"


def new_token() -> str:
    """A fresh random token (256 bits, URL-safe)."""
    return secrets.token_urlsafe(32)


def load_token(path: str | Path | None) -> str:
    """The token of `path`, else of `$BNMRTA_CONSOLE_TOKEN`, else a new one."""
    if path is None:
        env = os.environ.get(TOKEN_ENV, "").strip()
        return env if len(env) >= MIN_TOKEN else new_token()
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8").strip()
    except OSError as e:
        raise InputError(str(p), None, f"cannot read the token file: {e.strerror}") from None
    if len(text) < MIN_TOKEN:
        raise InputError(str(p), None, f"the token must be at least {MIN_TOKEN} characters")
    if p.stat().st_mode & (stat.S_IRGRP | stat.S_IROTH):
        warnings.warn(f"{p}: token file readable by others (chmod 600 it)", stacklevel=2)
    return text


def token_matches(expected: str, given: str | None) -> bool:
    return given is not None and hmac.compare_digest(expected.encode(), given.encode())


def bearer(header: str | None) -> str | None:
    """The token of an `Authorization: Bearer TOKEN` header (None when absent or another
    scheme)."""
    if not header:
        return None
    scheme, _, value = header.partition(" ")
    return value.strip() if scheme.lower() == "bearer" and value.strip() else None


def is_local(host: str | None) -> bool:
    """Whether a client address is this machine's loopback."""
    if host is None:
        return False
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
