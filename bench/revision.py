"""A git revision's `src/` unpacked into a folder, and runs of a benchmark's child with it
against this tree, alternating (`PYTHONPATH` first): `bench/against.py`, `bench/kb.py`,
`bench/campaign.py --only against`, `bench/success_rates.py --against`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def unpack_src(ref: str, into: Path) -> Path:
    """`git archive REF src` extracted into `into`; the path of its `src`."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref, "src"],
                             check=True, capture_output=True).stdout
    tar = into / "src.tar"
    tar.write_bytes(archive)
    with tarfile.open(tar) as tf:
        tf.extractall(into, filter="data")
    return into / "src"


THIS_TREE = "this tree"


def alternate(ref: str, argv: Sequence[str], rounds: int, *,
              threads: bool = False) -> tuple[dict[str, list[Any]], list[float]]:
    """Run `python ARGV...` `rounds` times with REF's `src` first on `PYTHONPATH` and as often
    with this tree's, alternating (the order flipped every round, so a shared machine's load
    falls on both alike), in a scratch folder. Returns, per source (REF, `THIS_TREE`), the
    last line of each run's output parsed as JSON (a solver may print before it), and the load
    average after each run. `threads=False` pins BLAS to one thread (`OPENBLAS_NUM_THREADS`)."""
    with tempfile.TemporaryDirectory(prefix="bnmrta-against-") as tmp:
        sources = {ref: str(unpack_src(ref, Path(tmp))), THIS_TREE: str(ROOT / "src")}
        got: dict[str, list[Any]] = {k: [] for k in sources}
        loads: list[float] = []
        for i in range(rounds):
            order = list(sources.items())
            for name, src in (order if i % 2 == 0 else order[::-1]):
                env = {**os.environ, "PYTHONPATH": src}
                if not threads:
                    env["OPENBLAS_NUM_THREADS"] = "1"
                done = subprocess.run([sys.executable, *argv], env=env, check=True,
                                      capture_output=True, text=True, cwd=tmp)
                got[name].append(json.loads(done.stdout.strip().splitlines()[-1]))
                loads.append(os.getloadavg()[0])
    return got, loads
