"""Reading input files (bounded, UTF-8, YAML or JSON) and writing them atomically.

Every reader here refuses a file over `bnmrta.limits` (`BNMRTA_MAX_FILE_BYTES`) before parsing it,
decodes it as UTF-8 with the position of a bad byte in the error, and turns every failure into an
`InputError` naming the file: no input can raise anything else.
"""

from __future__ import annotations

import gc
import json
import os
import re
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import yaml

from bnmrta.errors import InputError
from bnmrta.limits import FILE_BYTES_ENV, current_limits, over_limit

#: How many values a document may expand to, per byte of its text (YAML aliases can make a
#: small file a huge, or cyclic, tree; plain text needs at least one byte per value).
_VALUES_PER_BYTE = 2


def read_text(path: str | Path, *, encoding: str = "utf-8-sig") -> str:
    """A text file's content, at most the file-size limit, with universal newlines."""
    p = Path(path)
    limit = current_limits().file_bytes
    try:
        with open(p, "rb") as f:
            data = f.read(limit + 1)
    except FileNotFoundError:
        raise InputError(str(p), None, "no such file") from None
    except IsADirectoryError:
        raise InputError(str(p), None, "is a directory, not a file") from None
    except OSError as e:
        raise InputError(str(p), None, f"cannot read: {e.strerror or e}") from None
    if len(data) > limit:
        raise InputError(str(p), None, over_limit("bytes or more", limit + 1, limit,
                                                  FILE_BYTES_ENV))
    try:
        text = data.decode(encoding)
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise InputError(str(p), f"line {line}",
                         f"not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start})"
                         ) from None
    return text.replace("\r\n", "\n").replace("\r", "\n")


def _construct_mapping(loader: Any, node: yaml.MappingNode) -> dict[Any, Any]:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue
        key = loader.construct_object(key_node, deep=False)
        try:
            duplicate = key in seen
            seen.add(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping", node.start_mark, "found unhashable key",
                key_node.start_mark) from None
        if duplicate:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping", node.start_mark,
                f"found duplicate key {key!r}", key_node.start_mark)
    loader.flatten_mapping(node)
    return dict(loader.construct_pairs(node))


#: The safe loader (libyaml's when installed: twice as fast), refusing duplicate keys.
_Loader: Any = type("_Loader", (getattr(yaml, "CSafeLoader", yaml.SafeLoader),), {})
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
# YAML 1.2 reads `1e-6` and `2.5e3` as numbers; PyYAML (YAML 1.1) makes them strings, which the
# strict mission types would then refuse. Checked after YAML 1.1's own int and float patterns.
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


def _check_size(doc: Any, budget: int, source: str) -> None:
    """Walk the parsed tree without recursion; more values than `budget` (an alias bomb, or a
    cycle) is an error, so nothing downstream ever walks an exponential or endless tree."""
    stack = [doc]
    seen = 0
    while stack:
        node = stack.pop()
        seen += 1
        if seen > budget:
            raise InputError(source, None, f"the document expands to more than {budget:,} "
                                           "values (YAML aliases repeating or containing "
                                           "themselves?)")
        if isinstance(node, dict):
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)


@contextmanager
def paused_gc() -> Iterator[None]:
    """Hold off the cyclic garbage collector while a large document is built: parsing and
    validation create no garbage cycles, and each full collection walks every object made so
    far, which made loading 40,000 robots 2.5 times slower (bench/loading.py)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def parse_document(text: str, source: str, *, as_json: bool = False) -> Any:
    """Parse YAML (or JSON) text; a syntax error names the source and line."""
    with paused_gc():
        doc = _parse(text, source, as_json)
    _check_size(doc, _VALUES_PER_BYTE * len(text) + 16, source)
    return doc


def _parse(text: str, source: str, as_json: bool) -> Any:
    try:
        if as_json:
            try:
                return json.loads(text, object_pairs_hook=_no_duplicates)
            except json.JSONDecodeError as e:
                raise InputError(source, f"line {e.lineno}", f"invalid JSON: {e.msg}") from None
            except ValueError as e:
                raise InputError(source, None, f"invalid JSON: {e}") from None
        try:
            return yaml.load(text, Loader=_Loader)
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            where = f"line {mark.line + 1}" if mark is not None else None
            problem = getattr(e, "problem", None) or str(e).splitlines()[0]
            raise InputError(source, where, f"invalid YAML: {problem}") from None
    except RecursionError:
        raise InputError(source, None, "nested too deeply") from None


def read_document(path: str | Path) -> Any:
    """Read and parse a YAML (or, for a .json file, JSON) file, bounded in size."""
    p = Path(path)
    return parse_document(read_text(p), str(p), as_json=p.suffix.lower() == ".json")


def write_atomic(path: str | Path, data: str | bytes) -> None:
    """Write via a temporary file in the same folder and rename: never a half-written file.

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_atomic(Path(d) / "new" / "m.yaml", "robots: [R1, R2]  # a comment")
    ...     print(read_document(Path(d) / "new" / "m.yaml"))
    {'robots': ['R1', 'R2']}
    """
    write_together({Path(path): data})


def write_together(files: Mapping[Path, str | bytes]) -> None:
    """Write several files all or nothing: each is written to a temporary file beside it and
    synced before any is renamed into place, so a full disk or an unwritable folder for the
    last leaves the first untouched (only a failing rename, in a folder just written to, could
    part them).

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     a, b = Path(d) / "a.txt", Path(d) / "b.txt"
    ...     write_together({a: "one", b: b"two"})
    ...     print(a.read_text(), b.read_text())
    one two
    """
    staged: list[tuple[str, Path]] = []
    try:
        for path, data in files.items():
            staged.append((_staged_file(path, data), path))
        for tmp, path in staged:
            os.replace(tmp, path)
    finally:
        for tmp, _ in staged:
            Path(tmp).unlink(missing_ok=True)


def _staged_file(path: Path, data: str | bytes) -> str:
    """`data` in a synced temporary file in `path`'s folder (made if missing); its name."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file ordinary permissions
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return tmp
