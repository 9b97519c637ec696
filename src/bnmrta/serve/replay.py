"""A finished report replayed in the console, with a time slider: `bnmrta serve REPORT`.

The report's `run.mcap` holds the mission, every event and every true pose sample
(`bnmrta.report.mcap.read_recording`). The state at mission time `t` is the same fold as a
live console's (`MissionView`) of the events and poses up to `t`; moving forward folds only
what lies in between (playing is cheap), moving back starts again from the beginning. A replay
takes no requests.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bnmrta.core.domain import Mission
from bnmrta.errors import InputError
from bnmrta.report.mcap import Recording, read_recording
from bnmrta.serve.source import NotAccepting
from bnmrta.serve.view import MissionView


class ReplaySource:
    """The `Source` of a recorded run (module docstring)."""

    mode = "replay"

    def __init__(self, recording: Recording) -> None:
        self.mission: Mission = recording.mission
        self.events = sorted(recording.events, key=lambda e: float(e.get("t", 0.0)))
        self.poses = sorted(recording.poses, key=lambda p: p[0])
        last = [float(self.events[-1].get("t", 0.0))] if self.events else []
        last += [self.poses[-1][0]] if self.poses else []
        end = recording.meta.get("end_time")
        self.end = float(end) if end is not None else max(last, default=0.0)
        self.verdict = recording.meta.get("verdict", "")
        self._lock = threading.Lock()
        self._reset()

    @classmethod
    def from_report(cls, folder: str | Path) -> ReplaySource:
        """The replay of a report folder (or of a `.mcap` file); InputError when it has none."""
        p = Path(folder)
        path = p if p.suffix == ".mcap" else p / "run.mcap"
        if not path.exists():
            raise InputError(str(path), None, "no recording here (a report written by "
                                              "bnmrta run --report or launch --report)")
        try:
            return cls(read_recording(path))
        except (ValueError, OSError) as e:
            raise InputError(str(path), None, f"not a bnmrta recording: {e}") from None

    def _reset(self) -> None:
        self._view = MissionView(self.mission)
        self._at, self._i, self._j = 0.0, 0, 0

    def _seek(self, t: float | None) -> MissionView:
        """The view at mission time `t` (the end when None), folded forward from the last."""
        t = self.end if t is None else min(max(0.0, float(t)), self.end)
        if t < self._at:
            self._reset()
        v = self._view
        while self._i < len(self.events) and float(self.events[self._i].get("t", 0.0)) <= t:
            v.apply(self.events[self._i])
            self._i += 1
        while self._j < len(self.poses) and self.poses[self._j][0] <= t:
            pt, rid, x, y = self.poses[self._j]
            v.move(pt, rid, x, y)
            self._j += 1
        self._at = v.t = t
        if t >= self.end and not v.over:
            v.finish(self.verdict, t)
        return v

    def snapshot(self, at: float | None = None) -> dict[str, Any]:
        with self._lock:
            snap = self._seek(at).snapshot()
        snap["mode"] = self.mode
        snap["mission"]["end_time"] = self.end
        return snap

    def part(self, name: str, at: float | None = None) -> list[dict[str, Any]]:
        with self._lock:
            return self._seek(at).part(name)

    def delta(self, since: int) -> dict[str, Any]:
        with self._lock:
            return self._seek(self._at).delta(since)

    def rev(self) -> int:
        with self._lock:
            return self._view.rev

    def listen(self, notify: Callable[[], None]) -> Callable[[], None]:
        """A recording does not change by itself: nothing to tell."""
        return lambda: None

    def submit(self, doc: dict[str, Any], source: str) -> dict[str, Any]:
        raise NotAccepting("a replayed report takes no requests")
