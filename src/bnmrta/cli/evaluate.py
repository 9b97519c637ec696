"""`bnmrta evaluate CAMPAIGN.yaml --out DIR [--scheduler ADDRESS] [--workers N] [--flush-every S]`.

Checks the campaign file (families, parameters, policies, table sets) and the cluster before
anything is written, runs every mission the folder does not hold yet on Dask (a rerun resumes),
and writes `DIR/missions.parquet`, `DIR/attempts.parquet` and `DIR/report.md`. Ctrl-C keeps what
has arrived (exit 130); run the same command again to carry on.
"""

from __future__ import annotations

from pathlib import Path

from rich.console import Console

from bnmrta.evaluation.campaign import load_campaign
from bnmrta.evaluation.report import write_campaign_report
from bnmrta.evaluation.runner import FLUSH_EVERY, evaluate


def evaluate_command(campaign_path: Path, out: Path, scheduler: str | None,
                     workers: int | None, *, flush_every: float = FLUSH_EVERY,
                     console: Console | None = None) -> int:
    """Run the campaign; 0 when it finished (failed missions are results, not errors)."""
    con = console or Console(stderr=True, highlight=False)
    campaign = load_campaign(campaign_path)
    try:
        outcome = evaluate(campaign, out, scheduler=scheduler, workers=workers, console=con,
                           report=write_campaign_report, flush_every=flush_every)
    except KeyboardInterrupt:
        con.print(f"interrupted: the runs that finished are kept in {out}; run the same "
                  "command again to resume", markup=False)
        return 130
    con.print(f"campaign {campaign.name}: {len(campaign.cells)} cells x "
              f"{campaign.spec.missions} missions x {len(campaign.policies)} policies; "
              f"{outcome.runs} runs on {outcome.workers} workers in {outcome.seconds:.1f} s "
              f"({outcome.skipped} already done, {outcome.errors} failed with an error); "
              f"wrote {outcome.missions}, {outcome.attempts} and {out / 'report.md'}",
              markup=False, soft_wrap=True)
    return 0
