"""A mission's events on the terminal, as they happen (rich).

Used by `bnmrta run` and `bnmrta world`: each MRTA process with its rate table and allocation,
and one line per release, start, completion, failure and fault.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from rich.console import Console
from rich.table import Table

log = logging.getLogger("bnmrta.console")

#: a live world prints an allocation's rate table up to this many bidders, else its assignments
WORLD_TABLE_ROWS = 12

_SHOWN = {"task_released": "released", "task_started": "starts", "task_completed": "completed",
          "task_failed": "failed", "task_abandoned": "leaves", "robot_failure": "FAILED",
          "obstacle_sensed": "sensed an unknown obstacle", "obstacle_appeared": "obstacle appeared",
          "takeover": "backup took over", "auctioneer_elected": "elected auctioneer",
          "target_found": "found the target", "target_not_found": "found no target",
          "skill_degradation": "skill degraded", "node_crashed": "computer died"}


def event_printer(console: Console,
                  table_rows: int | None = None) -> Callable[[dict[str, Any]], None]:
    """Print a mission's events as they happen; an allocation with its rate table, or, with
    more bidders than `table_rows`, only its assignments (a 50-robot table costs the printing
    process a few hundred ms of CPU, which a live team on the same machine would feel)."""
    def show(ev: dict[str, Any]) -> None:
        kind = ev["kind"]
        t = float(ev.get("t", 0.0))
        if kind == "allocation":
            console.print(f"[bold]MRTA process {ev['process']}[/bold] at {t:.2f} s, "
                          f"auctioneer {ev['robot']} ({'; '.join(ev['reasons'])})")
            if table_rows is None or len(ev["robots"]) <= table_rows:
                console.print(rate_table(ev))
            else:
                given = ", ".join(f"{tid} {'+'.join(rs)}"
                                  for tid, rs in sorted(ev["assignments"].items()))
                console.print(f"  {len(ev['robots'])} bidders, {len(ev['tasks'])} tasks: "
                              f"{given or 'nothing allocated'}", highlight=False, markup=False)
            return
        if kind == "request_sent":
            spec = ev.get("spec", {})
            what = spec.get("robot") or spec.get("task") or ""
            console.print(f"[dim]{t:8.2f}s[/dim] operator {ev.get('op')} "
                          f"{what.get('id', '') if isinstance(what, dict) else what}",
                          highlight=False)
            return
        if kind not in _SHOWN:
            return
        who = ev.get("robot") or ""
        what = ev.get("task") or ev.get("of") or ""
        extra = f" ({ev.get('reason')})" if kind in ("task_failed", "task_abandoned") else ""
        console.print(f"[dim]{t:8.2f}s[/dim] {who:>4} {_SHOWN[kind]} {what}{extra}",
                      highlight=False)
    return show


def rate_table(ev: dict[str, Any]) -> Table:
    """An allocation event's rate table, each robot's awarded rate in bold green."""
    held = {r: t for t, rs in ev["assignments"].items() for r in rs}
    tab = Table()
    tab.add_column("robot")
    for t in ev["tasks"]:
        tab.add_column(t, justify="right")
    tab.add_column("takes")
    for rid, row in zip(ev["robots"], ev["rates"], strict=True):
        cells = [f"[bold green]{v:.6f}[/]" if held.get(rid) == t else f"{v:.6f}"
                 for t, v in zip(ev["tasks"], row, strict=True)]
        tab.add_row(rid, *cells, held.get(rid, "-"))
    return tab


class DeferredPrinter:
    """Runs a console printer on its own thread, a moment after the events arrive.

    Why: rendering an allocation (a rich table) takes the world process milliseconds of CPU,
    and on one machine that CPU is taken from the robots right while they receive the award.
    Printing a fifth of a second later keeps the output in order and off the round trip."""

    def __init__(self, show: Callable[[dict[str, Any]], None], delay: float = 0.2) -> None:
        self._show, self._delay = show, delay
        self._items: list[dict[str, Any]] = []
        self._cond = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="bnmrta-printer", daemon=True)
        self._thread.start()

    def __call__(self, ev: dict[str, Any]) -> None:
        with self._cond:
            self._items.append(ev)
            self._cond.notify()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._items and not self._closed:
                    self._cond.wait()
                if not self._items and self._closed:
                    return
                closing = self._closed
            if not closing:
                time.sleep(self._delay)
            with self._cond:
                batch, self._items = self._items, []
            for ev in batch:
                try:
                    self._show(ev)
                except Exception:
                    log.exception("printing an event failed")

    def close(self, timeout: float = 5.0) -> None:
        """Print whatever is pending, then stop (bounded by `timeout`)."""
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout)
