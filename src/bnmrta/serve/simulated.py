"""A simulated run played on the wall clock for a console: `bnmrta run M --serve --speed S`.

`SimulatedRun` runs `run_mission` with a `Pace` in a background thread: the same events in the
same order as `bnmrta run`, each at its time divided by the speed. Every frame (a tenth of a
wall second) its `WorldFeed` moves the new events and the true poses into the hub the console
serves; requests from the console enter the simulation through `SimRuntime.call_soon` and one
`RequestSender`, so they reach the robots as messages, as they would live.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bnmrta.core.domain import Mission
from bnmrta.mission.monitor import EventSink, Monitor
from bnmrta.mission.result import MissionResult
from bnmrta.mission.simulate import Pace, run_mission
from bnmrta.runtime.sim import SimRuntime
from bnmrta.serve.dispatch import TeamDispatch
from bnmrta.serve.feed import WorldFeed
from bnmrta.serve.hub import Frame, ViewHub
from bnmrta.serve.source import HubSource
from bnmrta.world.sim import World


class SimulatedRun:
    """One mission simulated at `speed` in a thread, its console source in `source`."""

    def __init__(self, mission: Mission, *, speed: float = 1.0, seed: int | None = None,
                 kb_dir: str | Path | None = None, on_event: EventSink | None = None,
                 frame: float = 0.1, **run_options: Any) -> None:
        if not speed > 0:
            raise ValueError(f"speed {speed!r}: simulated seconds per wall second, > 0")
        self.mission = mission
        self.speed, self.seed, self.kb_dir, self.frame = speed, seed, kb_dir, frame
        self.on_event = on_event
        self.run_options = run_options
        self.hub = ViewHub.of(mission)
        self.source = HubSource("simulation", self.hub)
        self.result: MissionResult | None = None
        self.error: BaseException | None = None
        self.runtime: SimRuntime | None = None
        self.feed: WorldFeed | None = None
        self.started = threading.Event()
        self.done = threading.Event()
        self._halt = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bnmrta-simulation",
                                        daemon=True)

    def start(self) -> SimulatedRun:
        self._thread.start()
        return self

    def stop(self, timeout: float | None = 10.0) -> None:
        """End the run early (verdict "stopped") and wait for its thread."""
        self._halt.set()
        if self.runtime is not None:
            self.runtime.call_soon(lambda: None)     # wake a loop that is waiting
        if self._thread.is_alive():
            self._thread.join(timeout)

    def wait(self, timeout: float | None = None) -> MissionResult:
        """The result once the run ended (TimeoutError after `timeout`); re-raises its error."""
        if not self.done.wait(timeout):
            raise TimeoutError(f"the simulated run did not end within {timeout} s")
        if self.error is not None:
            raise self.error
        assert self.result is not None
        return self.result

    def _watch(self, runtime: SimRuntime, world: World, monitor: Monitor) -> Callable[[], None]:
        """Called on the simulation's thread once the team runs: wire the console in."""
        self.runtime = runtime
        self.source.dispatch = TeamDispatch(
            runtime, runtime.call_soon, self.mission,
            known_tasks=lambda: {t["id"] for t in self.hub.part("tasks")}, emit=monitor.emit)
        feed = self.feed = WorldFeed(lambda: (world, monitor), [self.hub.push])
        self.started.set()

        def frame() -> None:
            feed()
        return frame

    def _run(self) -> None:
        try:
            self.result = run_mission(
                self.mission, self.seed, kb_dir=self.kb_dir, on_event=self.on_event,
                pace=Pace(self.speed, watch=self._watch, frame=self.frame,
                          halt=self._halt.is_set), **self.run_options)
            r = self.result
            self.hub.push(Frame(t=r.end_time, verdict=r.verdict))
        except BaseException as e:
            self.error = e
            self.hub.push(Frame(t=self.hub.view.t, verdict=f"error: {e}"))
        finally:
            self.started.set()
            self.done.set()
