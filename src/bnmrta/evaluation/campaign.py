"""Campaign files: which missions to generate and which policies to run on every one of them.

A campaign is a YAML document::

    name: quick
    seed: 0                 # missions of a cell use seeds seed, seed + 1, ...
    missions: 20            # missions per cell
    world: {time_limit: 200}    # optional: merged into every generated mission's `world:`
    max_processes: 500      # a run past this many MRTA processes is stopped (a livelock)
    stall_limit: 120        # mission seconds without progress: the run has stalled
    families:
      - family: search_rescue
        params: {robots: 6}
        grid: {sites: [2, 3]}   # optional: one cell per combination of these values
      - family: warehouse
    policies:
      - {allocation: exact, rates: networks, tables: expert}
      - {allocation: exact, rates: cost}
      - {name: mine, allocation: mypkg.alloc:solve}

A *cell* is a family with one set of parameters; a *unit* is one mission of a cell (its seed),
run under every policy with the same mission and the same seed: common random numbers, so the
policies' differences are paired. `load_campaign` checks everything a run would need (families,
parameters, policies and their plug-ins, table sets) and names the file and field of the first
problem; nothing is run or written before it passes.

>>> c = load_campaign("campaigns/quick.yaml")
>>> len(c.cells), len(c.units()), [p.id for p in c.policies]
(2, 16, ['exact/networks/expert', 'exact/cost', 'greedy/networks/expert'])
"""

from __future__ import annotations

import hashlib
import itertools
import json
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from bnmrta.core.domain import AllocatorName, Mission, RateModelName
from bnmrta.core.tables import TableSet
from bnmrta.errors import InputError
from bnmrta.evaluation.families import family_named, generate
from bnmrta.evaluation.policies import allocator, rate_model
from bnmrta.io.files import read_document
from bnmrta.io.mission_file import _field_path
from bnmrta.io.tables_file import UnnormalisedTablesWarning, load_tables


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class PolicySpec(_Strict):
    """An allocator, a rate model and the table set the networks use."""

    name: str | None = None
    allocation: AllocatorName = "exact"
    rates: RateModelName = "networks"
    tables: str = "expert"

    @property
    def id(self) -> str:
        """The policy's name in results: given, or allocator/rate model[/table set]."""
        if self.name:
            return self.name
        tables = f"/{Path(self.tables).stem}" if self.rates == "networks" else ""
        return f"{self.allocation}/{self.rates}{tables}"


class FamilySpec(_Strict):
    family: str
    params: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, list[Any]] = Field(default_factory=dict)


class CampaignSpec(_Strict):
    name: str = "campaign"
    seed: Annotated[int, Field(ge=0)] = 0
    missions: Annotated[int, Field(ge=1)] = 10
    world: dict[str, Any] = Field(default_factory=dict)
    #: a run past this many MRTA processes is stopped as a failed mission (a livelock)
    max_processes: Annotated[int, Field(ge=1)] = 500
    #: a run with no progress for this many mission seconds has stalled (a failed mission)
    stall_limit: Annotated[float, Field(gt=0)] = 120.0
    families: Annotated[list[FamilySpec], Field(min_length=1)]
    policies: Annotated[list[PolicySpec], Field(min_length=1)]


@dataclass(frozen=True)
class Cell:
    """One family with one set of parameters (the grid's values filled in)."""

    key: str
    family: str
    params: tuple[tuple[str, Any], ...]


@dataclass(frozen=True)
class Unit:
    """One mission of a cell, to be run under every policy of the campaign."""

    cell: Cell
    seed: int


@dataclass(frozen=True)
class Campaign:
    """A checked campaign: its cells, its policies (with their table sets resolved)."""

    spec: CampaignSpec
    source: str
    base_dir: Path
    cells: tuple[Cell, ...]
    policies: tuple[PolicySpec, ...]
    tables: Mapping[str, TableSet]

    @property
    def name(self) -> str:
        return self.spec.name

    def units(self) -> list[Unit]:
        """Every mission of every cell, cell by cell, in seed order."""
        seeds = range(self.spec.seed, self.spec.seed + self.spec.missions)
        return [Unit(c, s) for c in self.cells for s in seeds]

    def table_ref(self, policy: PolicySpec) -> str:
        """The key of the policy's table set in `tables` (names stay names, files absolute)."""
        return _table_key(policy.tables, self.base_dir)

    def mission(self, unit: Unit) -> Mission:
        """The unit's mission, with the campaign's `world:` merged in."""
        return unit_mission(unit, self.spec.world)

    def fingerprint(self) -> str:
        """What identifies the runs' results: a rerun into the same folder must match it."""
        doc = self.spec.model_dump(mode="json", exclude={"name"})
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def unit_mission(unit: Unit, world: Mapping[str, Any]) -> Mission:
    """Generate the unit's mission and merge `world` into its `world:` (the same for every
    policy: generated once per unit)."""
    m = generate(unit.cell.family, unit.seed, dict(unit.cell.params))
    if world:
        doc = m.world.model_dump(mode="json")
        doc.update(world)
        m = m.model_copy(update={"world": type(m.world).model_validate(doc)})
    return m


def _table_key(ref: str, base_dir: Path) -> str:
    if ref in ("expert", "thesis-as-run", "thesis-trained"):
        return ref
    p = Path(ref)
    return str((p if p.is_absolute() else base_dir / p).resolve())


def load_campaign(path: str | Path) -> Campaign:
    """Read and check a campaign file (InputError naming the file and field)."""
    p = Path(path)
    doc = read_document(p)
    source = str(p)
    if not isinstance(doc, dict):
        raise InputError(source, None, "a campaign must be a mapping with families and "
                                       "policies")
    try:
        spec = CampaignSpec.model_validate(doc)
    except ValidationError as e:
        err = e.errors()[0]
        loc = tuple(x for x in err["loc"] if not (isinstance(x, str) and x.startswith(
            "function")))
        raise InputError(source, _field_path(loc, doc),
                         err["msg"].removeprefix("Value error, ")) from None
    base = p.resolve().parent
    cells = _cells(spec, source)
    _check_world(spec, source)
    tables = _check_policies(spec, source, base)
    ids = [pol.id for pol in spec.policies]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise InputError(source, "policies", f"two policies are called {dup[0]!r}; give one "
                                             f"a name")
    return Campaign(spec, source, base, cells, tuple(spec.policies), tables)


def _cells(spec: CampaignSpec, source: str) -> tuple[Cell, ...]:
    out: list[Cell] = []
    for i, fs in enumerate(spec.families):
        fam = family_named(fs.family, source, f"families[{i}].family")
        for k, values in fs.grid.items():
            if not values:
                raise InputError(source, f"families[{i}].grid.{k}", "give at least one value")
        names = list(fs.grid)
        for combo in itertools.product(*(fs.grid[k] for k in names)):
            given = {**fs.params, **dict(zip(names, combo, strict=True))}
            where = f"families[{i}].params" if not names else f"families[{i}]"
            resolved = fam.resolve(given, source, where)
            shown = ",".join(f"{k}={given[k]}" for k in sorted(given))
            key = f"{fam.name}[{shown}]" if shown else fam.name
            out.append(Cell(key, fam.name, tuple(sorted(
                (k, v) for k, v in resolved.items() if k in given))))
    keys = [c.key for c in out]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise InputError(source, "families", f"cell {dup[0]} is listed twice")
    return tuple(out)


def _check_world(spec: CampaignSpec, source: str) -> None:
    """The `world:` override must make a valid world for a generated mission."""
    if not spec.world:
        return
    probe = generate(spec.families[0].family, spec.seed)
    doc = probe.world.model_dump(mode="json")
    doc.update(spec.world)
    try:
        type(probe.world).model_validate(doc)
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(x) for x in err["loc"])
        raise InputError(source, f"world.{loc}" if loc else "world",
                         err["msg"].removeprefix("Value error, ")) from None


def _check_policies(spec: CampaignSpec, source: str, base: Path) -> dict[str, TableSet]:
    tables: dict[str, TableSet] = {}
    for i, pol in enumerate(spec.policies):
        for field, load in (("allocation", allocator), ("rates", rate_model)):
            try:
                load(getattr(pol, field))
            except ValueError as e:
                raise InputError(source, f"policies[{i}].{field}", str(e)) from None
        key = _table_key(pol.tables, base)
        if key in tables:
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UnnormalisedTablesWarning)
                tables[key] = load_tables(key)
        except InputError as e:
            raise InputError(source, f"policies[{i}].tables", f"{pol.tables}: "
                                                              f"{e.message}") from None
    return tables
