"""Table sets by name or by file: `expert`, `thesis-as-run`, `thesis-trained`, or a path."""

from __future__ import annotations

import json
import warnings
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from bnmrta.core.tables import TableError, TableSet, expert_tables, thesis_as_run_tables
from bnmrta.errors import InputError, UnusedTablesWarning
from bnmrta.io.files import read_document, write_atomic

if TYPE_CHECKING:
    from bnmrta.core.domain import Mission

NAMED = ("expert", "thesis-as-run", "thesis-trained")


class UnnormalisedTablesWarning(UserWarning):
    """A table set whose rows do not sum to one was loaded on purpose."""


def load_tables(ref: str, *, base_dir: str | Path | None = None) -> TableSet:
    """A named table set, or a table file (a path, relative to `base_dir` when given).

    >>> load_tables("expert").normalised
    True
    >>> trained = load_tables("thesis-trained")          # Tables 10.1-10.10
    >>> trained.name, trained.normalised, float(trained.f_for("T1")[0, 0, 0])
    ('thesis-trained', True, 0.9999990811)
    """
    if ref == "expert":
        return expert_tables()
    if ref == "thesis-as-run":
        warnings.warn("table set 'thesis-as-run': the H table's rows do not sum to one (the "
                      "thesis's own code); use it only to reproduce Chapters 8-9",
                      UnnormalisedTablesWarning, stacklevel=2)
        return thesis_as_run_tables()
    if ref == "thesis-trained":
        # Tables 10.1-10.10 only: C, D and K are the expert tables (docs/tables-format.md).
        res = resources.files("bnmrta") / "data" / "tables" / "thesis-trained.yaml"
        with resources.as_file(res) as p:
            return _from_file(p, name="thesis-trained", partial=True)
    p = Path(ref)
    if base_dir is not None and not p.is_absolute():
        p = Path(base_dir) / p
    if not p.exists():
        raise InputError(ref, "cpts", f"no table set of that name ({', '.join(NAMED)}) "
                                      "and no such file")
    ts = _from_file(p)
    if not ts.normalised:
        raise InputError(str(p), "normalised", "table files must be normalised; only the "
                                               "named set 'thesis-as-run' may be otherwise")
    return ts


def _from_file(path: Path, name: str | None = None, *, partial: bool = False) -> TableSet:
    data = read_document(path)
    if not isinstance(data, dict):
        raise InputError(str(path), None, "a table set must be a mapping")
    try:
        return TableSet.from_dict(data, name=name or str(data.get("name", path.stem)),
                                  partial=partial)
    except (TableError, KeyError, TypeError, ValueError, OverflowError) as e:
        raise InputError(str(path), None, str(e)) from None


def mission_skills(mission: Mission) -> set[str]:
    """Every skill a mission names: its catalogue, its robots' and its tasks'."""
    out = set(mission.skills or ())
    out.update(s for r in mission.robots for s in r.skills)
    out.update(s for t in mission.tasks for s in t.skills)
    out.update(t.robots.all_with for t in mission.tasks if t.robots.all_with)
    return out


def check_tables_for_mission(tables: TableSet, mission: Mission, source: str) -> None:
    """Warn (`UnusedTablesWarning`) about K tables for skills the mission never names.

    A table set does not belong to one mission, so such tables are not an error of the set;
    combined with a mission they are dead weight, and often a misspelt skill (`camra`)
    whose robots then silently get the default K table."""
    unused = tables.unused_k_tables(mission_skills(mission))
    if unused:
        warnings.warn(f"{source}: table set {tables.name!r} has K tables for skills no robot or "
                      f"task of mission {mission.name!r} has: {', '.join(unused)} (misspelt?)",
                      UnusedTablesWarning, stacklevel=2)


def mission_tables(mission: Mission, override: str | None = None) -> TableSet:
    """The table set a mission names (`cpts:`, or `override`; a file relative to the mission
    file's folder), checked against the mission (tables for skills it never names warn)."""
    ref = override or mission.cpts
    tables = load_tables(ref, base_dir=mission.extra.get("base_dir"))
    check_tables_for_mission(tables, mission, ref)
    return tables


def save_tables(tables: TableSet, path: str | Path) -> None:
    """Write a table set as YAML (or JSON for a .json path), atomically."""
    write_atomic(path, tables_text(tables, path))


def tables_text(tables: TableSet, path: str | Path) -> str:
    """A table set's file content: JSON for a .json path, else YAML."""
    data = tables.to_dict()
    if Path(path).suffix.lower() == ".json":
        return json.dumps(data, indent=1)
    return ("# bnmrta table set (docs/tables-format.md)\n"
            + yaml.safe_dump(data, default_flow_style=None, sort_keys=False, width=110))
