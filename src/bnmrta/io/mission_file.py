"""Mission files: YAML or JSON documents validated into `bnmrta.core.domain.Mission`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from bnmrta.core.domain import Mission
from bnmrta.errors import InputError
from bnmrta.io.files import read_document


def _field_path(loc: tuple[Any, ...], doc: Any) -> str:
    """`tasks[2].robots`, with list positions shown as the item's id when it has one."""
    out = ""
    node = doc
    for part in loc:
        if isinstance(part, int):
            item = node[part] if isinstance(node, list) and part < len(node) else None
            ident = item.get("id") if isinstance(item, dict) else None
            out += f"[{ident}]" if isinstance(ident, str) else f"[{part}]"
            node = item
        elif isinstance(node, dict) and node.get("op") == part:
            continue    # a request's `op` tag (a tagged union) is not a field of its own
        else:
            out += ("." if out else "") + str(part)
            node = node.get(part) if isinstance(node, dict) else None
    return out or "(top level)"


def mission_from_document(doc: Any, source: str) -> Mission:
    if not isinstance(doc, dict):
        raise InputError(source, None, "a mission must be a mapping with robots and tasks")
    try:
        return Mission.model_validate(doc)
    except ValidationError as e:
        err = e.errors()[0]
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function")))
        msg = err["msg"].removeprefix("Value error, ")
        raise InputError(source, _field_path(loc, doc), msg) from None


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file; errors name the file and the field.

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
    mission = mission_from_document(read_document(p), str(p))
    extra = dict(mission.extra)
    extra.setdefault("base_dir", str(p.resolve().parent))
    return mission.model_copy(update={"extra": extra})


def mission_schema() -> str:
    """The JSON Schema of a mission file."""
    return json.dumps(Mission.model_json_schema(), indent=2)
