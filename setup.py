"""The optional compiled build: `BNMRTA_COMPILE=1 pip install --no-build-isolation .` compiles
the modules a simulated mission spends its time in with mypyc (the compiler of mypy, which
the test extra pins), for campaigns of thousands of missions. Without the variable the package
is plain Python, as `pip install .` and the editable install give it. Both run the same code
to the same results (`docs/compiled.md`; `.ci/run` checks it)."""

from __future__ import annotations

import os

from setuptools import setup

#: the simulation's hot path: the simulated runtime and its messages, the agents and their
#: settings, the simulated world, the knowledge base, exact inference, the exact allocator, and
#: the mission's run loop and monitor. Left out, besides every edge (io, cli, serve, report):
#: what measured no faster or slower compiled (the robots' assembly, the allocation problem
#: and result, the rate models: `docs/compiled.md`), the pydantic models, protocols, and frozen
#: dataclasses that cross process boundaries (`evaluation/runs.py`).
COMPILED = [
    "runtime/sim.py",
    "runtime/agenda.py",
    "runtime/message.py",
    "agents/framework.py",
    "agents/settings.py",
    "agents/execution.py",
    "agents/information.py",
    "agents/decision.py",
    "agents/mrta.py",
    "agents/knowledge.py",
    "agents/leadership.py",
    "agents/claims.py",
    "agents/evidence.py",
    "agents/estimation.py",
    "world/sim.py",
    "world/grid.py",
    "world/geometry.py",
    "world/travel.py",
    "world/streams.py",
    "world/uncertainty.py",
    "world/outcomes.py",
    "world/faults.py",
    "core/inference.py",
    "allocation/exact.py",
    "allocation/small.py",
    "kb.py",
    "mission/simulate.py",
    "mission/monitor.py",
]


def _extensions() -> list[object]:
    if os.environ.get("BNMRTA_COMPILE") != "1":
        return []
    from mypyc.build import mypycify

    return list(mypycify([f"src/bnmrta/{m}" for m in COMPILED], opt_level="3"))


setup(ext_modules=_extensions())
