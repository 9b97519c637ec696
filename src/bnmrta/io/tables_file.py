"""Table sets by name or by file: `expert`, `thesis-as-run`, `thesis-trained`, or a path."""

from __future__ import annotations

import json
import warnings
from importlib import resources
from pathlib import Path

import yaml

from bnmrta.core.domain import Mission
from bnmrta.core.tables import TableError, TableSet, expert_tables, thesis_as_run_tables
from bnmrta.errors import InputError
from bnmrta.io.files import read_document, write_atomic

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
        res = resources.files("bnmrta") / "data" / "tables" / "thesis-trained.yaml"
        with resources.as_file(res) as p:
            return _from_file(p, name="thesis-trained")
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


def mission_tables(mission: Mission, override: str | None = None) -> TableSet:
    """The table set a mission names (`cpts:`), or `override`; a file relative to the
    mission file's folder."""
    return load_tables(override or mission.cpts, base_dir=mission.extra.get("base_dir"))


def _from_file(path: Path, name: str | None = None) -> TableSet:
    data = read_document(path)
    if not isinstance(data, dict):
        raise InputError(str(path), None, "a table set must be a mapping")
    try:
        return TableSet.from_dict(data, name=name or str(data.get("name", path.stem)))
    except (TableError, KeyError, TypeError, ValueError) as e:
        raise InputError(str(path), None, str(e)) from None


def save_tables(tables: TableSet, path: str | Path) -> None:
    """Write a table set as YAML (or JSON for a .json path), atomically."""
    p = Path(path)
    data = tables.to_dict()
    if p.suffix.lower() == ".json":
        text = json.dumps(data, indent=1)
    else:
        text = ("# bnmrta table set (docs/tables-format.md)\n"
                + yaml.safe_dump(data, default_flow_style=None, sort_keys=False, width=110))
    write_atomic(p, text)
