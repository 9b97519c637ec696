"""Mission files: YAML or JSON documents validated into `bnmrta.core.domain.Mission`.

Loading is linear in the file's size and bounded (`bnmrta.limits`): the file's bytes first, then
the counts of robots and tasks before any of them is validated, then the planning grid's size
before the geometry check marks obstacles on it. Every failure is one `InputError` naming the
file and the field.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from bnmrta.core.domain import FieldError, Mission
from bnmrta.errors import InputError, UnstaffableTaskWarning
from bnmrta.io.files import paused_gc, read_document
from bnmrta.limits import GRID_CELLS_ENV, ROBOTS_ENV, TASKS_ENV, current_limits, over_limit


def _field_path(loc: tuple[Any, ...], doc: Any) -> str:
    """`tasks[T2].robots`, with list positions shown as the item's id when it has one."""
    out = ""
    node = doc
    for part in loc:
        if isinstance(part, int) and isinstance(node, list):
            item = node[part] if 0 <= part < len(node) else None
            ident = item.get("id") if isinstance(item, dict) else None
            out += f"[{ident}]" if isinstance(ident, str) else f"[{part}]"
            node = item
        elif isinstance(node, dict) and node.get("op") == part:
            continue    # a request's `op` tag (a tagged union) is not a field of its own
        else:
            out += ("." if out else "") + str(part)
            node = node.get(part) if isinstance(node, dict) else None
    return out or "(top level)"


def _check_counts(doc: dict[str, Any], source: str) -> None:
    """Refuse more robots or tasks than the limits before validating any of them."""
    limits = current_limits()
    for key, limit, env in (("robots", limits.robots, ROBOTS_ENV),
                            ("tasks", limits.tasks, TASKS_ENV)):
        items = doc.get(key)
        if isinstance(items, list) and len(items) > limit:
            raise InputError(source, key, over_limit(key, len(items), limit, env))


def _check_grid(mission: Mission, source: str) -> None:
    """Refuse a planning grid over `BNMRTA_MAX_GRID_CELLS` before anything builds it: the
    planner needs about 600 bytes per lattice point."""
    spec = mission.planning_map()
    cells = spec.lattice_size
    limit = current_limits().grid_cells
    if cells > limit:
        grid = ("the planning grid" if mission.map is not None else
                "the planning grid of the open area around robots and targets (no map given)")
        what = (f"lattice points in {grid} (bounds {[list(b) for b in spec.bounds]} at "
                f"resolution {spec.resolution:g})")
        raise InputError(source, "map.resolution" if mission.map is not None else "map",
                         over_limit(what, cells, limit, GRID_CELLS_ENV)
                         + " or coarsen the resolution")


def mission_from_document(doc: Any, source: str) -> Mission:
    """Validate a parsed document; errors name `source` and the field."""
    if not isinstance(doc, dict):
        raise InputError(source, None, "a mission must be a mapping with robots and tasks")
    _check_counts(doc, source)
    try:
        with paused_gc():
            mission = Mission.model_validate(doc)
        _check_grid(mission, source)
        mission.check_geometry()
    except FieldError as e:
        raise InputError(source, _field_path(e.loc, doc), str(e)) from None
    except ValidationError as e:
        err = e.errors()[0]
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function")))
        cause = (err.get("ctx") or {}).get("error")
        if isinstance(cause, FieldError):
            loc += cause.loc
        msg = err["msg"].removeprefix("Value error, ")
        raise InputError(source, _field_path(loc, doc), msg) from None
    return mission


def check_staffable(mission: Mission, source: str, doc: Any = None, *,
                    strict: bool = False) -> None:
    """Warn (`UnstaffableTaskWarning`), or with `strict` raise `InputError`, for every task that
    needs more robots, or more robots with its skills, than the mission has working."""
    for i, why in mission.unstaffable_tasks():
        field = _field_path(("tasks", i, "robots"), doc) if doc is not None else \
            f"tasks[{mission.tasks[i].id}].robots"
        message = f"{why}: it can never be staffed"
        if strict:
            raise InputError(source, field, message)
        warnings.warn(f"{source}: {field}: {message}", UnstaffableTaskWarning, stacklevel=3)


def load_mission(path: str | Path, *, strict: bool = False) -> Mission:
    """Read and validate a mission file; errors name the file and the field.

    A task that can never be staffed (more robots than the mission has) is a warning, or with
    `strict` an error.

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = Path(d) / "m.yaml"
    ...     _ = path.write_text("robots:\\n"
    ...                         "  - {id: R1, skills: [driving], battery: 3.3, position: [0, 0]}\\n"
    ...                         "tasks:\\n"
    ...                         "  - {id: T1, skills: [driving], target: [6, 8]}\\n")
    ...     m = load_mission(path)
    >>> m.robot("R1").battery, m.task("T1").target, m.cpts
    (3.3, (6.0, 8.0), 'expert')
    """
    p = Path(path)
    current_limits()  # a malformed limit variable is reported as itself, not as a field
    doc = read_document(p)
    mission = mission_from_document(doc, str(p))
    check_staffable(mission, str(p), doc, strict=strict)
    extra = dict(mission.extra)
    extra.setdefault("base_dir", str(p.resolve().parent))
    return mission.model_copy(update={"extra": extra})


def mission_schema() -> str:
    """The JSON Schema of a mission file."""
    return json.dumps(Mission.model_json_schema(), indent=2)
