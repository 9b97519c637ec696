"""Running a campaign on Dask: every unit not yet done, results stored as they arrive.

1. Check the output folder (another campaign's results are refused) and connect to the cluster
   (a local one by default); only then create the folder.
2. Skip what the folder already holds (a rerun resumes), scatter the table sets to every
   worker once, submit one task per unit (one mission, every policy still missing for it).
3. As units complete, their rows go to Parquet part files (a flush every couple of seconds);
   a unit whose worker died becomes error rows. A progress bar counts the runs.
4. Compact the parts into missions.parquet and attempts.parquet, then write the report.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from bnmrta.evaluation.campaign import Campaign, PolicySpec, Unit
from bnmrta.evaluation.cluster import check_workers, dask_client, dist
from bnmrta.evaluation.results import ResultStore
from bnmrta.evaluation.runs import UnitResult, base_row, error_row, run_unit

#: Seconds between two flushes of arrived results to a part file.
FLUSH_EVERY = 2.0


@dataclass(frozen=True)
class Outcome:
    """What a campaign run did."""

    runs: int
    skipped: int
    errors: int
    workers: int
    seconds: float
    missions: Path
    attempts: Path


def pending_units(campaign: Campaign, done: set[tuple[str, int, str]]
                  ) -> list[tuple[Unit, list[PolicySpec]]]:
    """Each unit with the policies it still lacks."""
    out = []
    for unit in campaign.units():
        missing = [p for p in campaign.policies if (unit.cell.key, unit.seed, p.id) not in done]
        if missing:
            out.append((unit, missing))
    return out


def evaluate(campaign: Campaign, out: Path, *, scheduler: str | None = None,
             workers: int | None = None, console: Console | None = None,
             report: Callable[[Path], Any] | None = None,
             flush_every: float = FLUSH_EVERY) -> Outcome:
    """Run the campaign into `out` (see the module docstring); the results that arrived are
    written every `flush_every` seconds (0: after each unit)."""
    con = console or Console(stderr=True, highlight=False)
    t0 = time.perf_counter()
    store = ResultStore(out, campaign.fingerprint(), campaign.spec.model_dump(mode="json"))
    store.check()
    plugins = [(f"policies[{i}].{f}", getattr(p, f)) for i, p in enumerate(campaign.policies)
               for f in ("allocation", "rates")]
    with dask_client(scheduler, workers) as client:
        n_workers = check_workers(client, plugins, campaign.source)
        store.lock()
        try:
            store.open()
            todo = pending_units(campaign, store.done())
            total = len(campaign.units()) * len(campaign.policies)
            runs = sum(len(ps) for _, ps in todo)
            errors = _run(client, campaign, store, todo, total, con, flush_every)
            missions, attempts = store.compact()
        finally:
            store.unlock()
    if report is not None:
        report(out)
    return Outcome(runs=runs, skipped=total - runs, errors=errors, workers=n_workers,
                   seconds=time.perf_counter() - t0, missions=missions, attempts=attempts)


def _run(client: Any, campaign: Campaign, store: ResultStore,
         todo: list[tuple[Unit, list[PolicySpec]]], total: int, con: Console,
         flush_every: float) -> int:
    tables = client.scatter(dict(campaign.tables), broadcast=True)
    futures = {}
    for i, (unit, pols) in enumerate(todo):
        refs = [campaign.table_ref(p) for p in pols]
        fut = client.submit(run_unit, unit, pols, tables, refs, campaign.name,
                            campaign.spec.world, campaign.spec.stall_limit,
                            campaign.spec.max_processes,
                            key=f"unit-{i}-{unit.cell.key}-{unit.seed}", pure=False)
        futures[fut] = (unit, pols)
    errors = 0
    last = time.monotonic()
    with Progress(TextColumn(f"[bold]{campaign.name}[/]"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("runs  {task.fields[errors]} errors"), TimeElapsedColumn(),
                  console=con, transient=False) as bar:
        task = bar.add_task("runs", total=total, completed=total - sum(
            len(p) for _, p in todo), errors=0)
        try:
            for fut in dist.as_completed(list(futures), loop=client.loop):
                unit, pols = futures.pop(fut)
                result = _result(fut, unit, pols, campaign)
                errors += sum(1 for r in result.missions if r.get("error"))
                store.add(result.missions, result.attempts)
                bar.update(task, advance=len(pols), errors=errors)
                if time.monotonic() - last >= flush_every:
                    store.flush()
                    last = time.monotonic()
        finally:
            store.flush()           # what arrived is kept, also when interrupted
    return errors


def _result(fut: Any, unit: Unit, pols: list[PolicySpec], campaign: Campaign) -> UnitResult:
    """The unit's rows, or error rows when its task failed as a whole (a worker died)."""
    try:
        result: UnitResult = fut.result()
        return result
    except Exception as e:      # the worker, not the mission: record it against every policy
        why = f"the unit's Dask task failed: {type(e).__name__}: {e}"
        return UnitResult([error_row(base_row(unit, p, campaign.name), why, 0.0)
                           for p in pols], [])
