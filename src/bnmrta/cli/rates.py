"""`bnmrta rates MISSION [--cpts SET] [--json]`: the success-rate table of the tasks released
at the start, as every robot would bid it from its start position (like Table 8.5)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from rich import box
from rich.console import Console
from rich.table import Table

from bnmrta.io.mission_file import load_mission
from bnmrta.io.tables_file import mission_tables
from bnmrta.rates import mission_rates


def rates_command(mission_path: Path, cpts: str | None, as_json: bool,
                  console: Console | None = None) -> int:
    """Print the table (or its JSON); bad input raises InputError."""
    m = load_mission(mission_path)
    ts = mission_tables(m, cpts)
    rt = mission_rates(m, tables=ts)
    if as_json:
        sys.stdout.write(json.dumps(rt.to_json_dict()) + "\n")
        return 0
    out = console or Console(highlight=False)
    out.print(f"Success rates, {m.name} (tables: {ts.name}, threshold {m.threshold:g})")
    table = Table(box=box.SIMPLE_HEAD)
    table.add_column("")
    for t in rt.tasks:
        table.add_column(t, justify="right")
    for i, r in enumerate(rt.robots):
        table.add_row(r, *(f"{v:.6f}" for v in rt.rates[i]))
    out.print(table)
    return 0
