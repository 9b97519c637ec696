#!/usr/bin/env python3
"""Developer entry point that needs nothing but Python: it makes `.venv`, installs the pinned
project into it, then runs the tests (`test`), the main mission (`run`) or the checks (`check`).
`compiled PROGRAM [ARGS]` runs a Python program with the compiled build instead (`setup.py`), in
`.venv-compiled`, rebuilt whenever a file of the package changed (it needs a C compiler)."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tomllib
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


COMPILED_VENV = ROOT / ".venv-compiled"
COMPILED_BIN = COMPILED_VENV / ("Scripts" if os.name == "nt" else "bin")


def _sources_digest() -> str:
    """What the compiled build was made from: the pins, the build script and every file of
    the package (its modules and its data: the build is installed, not linked)."""
    h = hashlib.sha256()
    package = [p for p in sorted((ROOT / "src").rglob("*"))
               if p.is_file() and "__pycache__" not in p.parts and ".egg-info" not in str(p)]
    for path in [ROOT / "pyproject.toml", ROOT / "setup.py", *package]:
        h.update(str(path.relative_to(ROOT)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def _interpreter() -> str:
    """The interpreter running this script (its base, outside any virtual environment)."""
    return f"{os.path.realpath(sys._base_executable)} {sys.version.split()[0]}"


def ensure_compiled() -> None:
    """Install the compiled build (non-editable, so the checkout's plain modules never shadow
    it) into `.venv-compiled`, with the mypy that `pyproject.toml` pins as the compiler, on
    the interpreter running this script: `/usr/bin/python3 scripts/dev.py compiled ...` makes
    it on that one (an environment made on another is made again; `docs/compiled.md`)."""
    stamp = COMPILED_VENV / ".installed"
    made_on = COMPILED_VENV / ".interpreter"
    if COMPILED_VENV.exists() and not (made_on.exists()
                                       and made_on.read_text() == _interpreter()):
        shutil.rmtree(COMPILED_VENV)
    if not (COMPILED_BIN / "python").exists():
        venv.EnvBuilder(with_pip=True).create(COMPILED_VENV)
        made_on.write_text(_interpreter())
    want = _sources_digest()
    if stamp.exists() and stamp.read_text() == want:
        return
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    tools = [r for r in project["project"]["optional-dependencies"]["test"]
             if r.startswith(("mypy==", "types-"))] + project["build-system"]["requires"]
    pip = [COMPILED_BIN / "python", "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    if _run(*pip, *tools, *project["project"]["dependencies"]) != 0:
        sys.exit("dev.py: installing the compiler (mypy) and the dependencies failed")
    # setuptools packs whatever its build folder holds: an earlier build's extension modules
    # (another module list) would be installed beside this one's
    shutil.rmtree(ROOT / "build", ignore_errors=True)
    os.environ["BNMRTA_COMPILE"] = "1"
    code = _run(*pip, "--no-build-isolation", "--no-deps", "--force-reinstall", ".")
    del os.environ["BNMRTA_COMPILE"]
    if code != 0:
        sys.exit("dev.py: building the compiled package failed")
    stamp.write_text(want)


def main(argv: list[str]) -> int:
    what = argv[0] if argv else "test"
    rest = argv[1:]
    if what == "test":
        ensure_env("test")
        # the whole suite runs on every core (pytest-xdist); the tests that run real processes
        # against the wall clock all go to one worker, one after another (tests/conftest.py)
        spread = [] if rest else ["-n", "auto", "--dist", "loadgroup"]
        code = _run(BIN / "python", "-m", "pytest", *spread, *rest)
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
    if what == "compiled":
        ensure_compiled()
        return _run(COMPILED_BIN / "python", *rest)
    if what == "bnmrta":
        ensure_env("test")
        return _run(BIN / "bnmrta", *rest)
    print("usage: python3 scripts/dev.py test|check|run|bench|compiled|bnmrta [args...]",
          file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
