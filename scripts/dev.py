#!/usr/bin/env python3
"""Developer entry point that needs nothing but Python: it makes `.venv`, installs the pinned
project into it, then runs the tests (`test`), the main mission (`run`) or the checks (`check`)."""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
STAMP = VENV / ".installed"


def _run(*cmd: str | Path) -> int:
    print("+", " ".join(str(c) for c in cmd), flush=True)
    return subprocess.call([str(c) for c in cmd], cwd=ROOT)


def ensure_env(extras: str) -> None:
    """Create the virtual environment and install the project when the pins changed."""
    if not (BIN / "python").exists():
        venv.EnvBuilder(with_pip=True).create(VENV)
    want = (ROOT / "pyproject.toml").read_text() + extras
    if STAMP.exists() and STAMP.read_text() == want:
        return
    pip = [BIN / "python", "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    if _run(*pip, "-e", f".[{extras}]") != 0:
        sys.exit("dev.py: installing the project failed")
    STAMP.write_text(want)


def main(argv: list[str]) -> int:
    what = argv[0] if argv else "test"
    rest = argv[1:]
    if what == "test":
        ensure_env("test")
        code = _run(BIN / "python", "-m", "pytest", *rest)
        return 0 if code == 5 and rest else code
    if what == "check":
        ensure_env("test")
        return _run(BIN / "ruff", "check", ".") or _run(BIN / "mypy")
    if what == "bench":
        ensure_env("test")
        return _run(BIN / "python", *rest)
    if what == "run":
        ensure_env("test")
        # the demo replaces its own earlier report (only once the new one is complete)
        mission = rest or ["missions/ch9_search_and_rescue.yaml", "--report", "report",
                           "--overwrite"]
        return _run(BIN / "bnmrta", "run", *mission)
    if what == "bnmrta":
        ensure_env("test")
        return _run(BIN / "bnmrta", *rest)
    print("usage: python3 scripts/dev.py test|check|run|bench|bnmrta [args...]", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
