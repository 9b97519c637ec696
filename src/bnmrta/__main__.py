"""`python -m bnmrta ...`: the `bnmrta` command (what `launch` starts its children with).

A live process (robot, world, router, launch) leaves with `os._exit` once its command returned:
zenoh's threads may outlive a closed session, and the exit code must not wait on them.
"""

from __future__ import annotations

import os
import sys

from bnmrta.cli.app import main

LIVE = ("robot", "world", "router", "launch")


def _run() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in LIVE:
        main()
        return
    code = 0
    try:
        main()
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


_run()
