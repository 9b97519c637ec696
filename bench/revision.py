"""A git revision's `src/` unpacked into a folder, for benchmarks that run it against this tree
in child processes (`PYTHONPATH` first): `bench/against.py`, `bench/campaign.py --only against`."""

from __future__ import annotations

import subprocess
import tarfile
from pathlib import Path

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
