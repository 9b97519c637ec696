"""Where a command's outputs go: checked before any work, and folders written whole.

A command checks each destination first (`check_output_file`, `check_output_folder`), so a
file where a folder is expected, a folder where a file is expected, or a place it may not write
is one `InputError` naming the option and the path before anything runs or is written.

`staged_folder` builds a folder's content in a hidden sibling, ``.NAME.partial-PID-XXXX``, and
moves it into place in one rename when the body finishes: a destination that already exists
(replaced only when the caller says so) is swapped with it atomically (Linux `renameat2`
``RENAME_EXCHANGE``; elsewhere two renames, recovered by the next run if interrupted between
them) and then deleted. A body that raises leaves the destination as it was and removes the
staging folder; a killed process leaves the destination as it was too, and its staging folder
is removed by the next `staged_folder` into the same destination.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from bnmrta.errors import InputError

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
_LEFTOVER = re.compile(r"\.(?P<name>.+)\.(?P<kind>partial|old)-(?P<pid>\d+)-[^/]+")


class DestinationTaken(FileExistsError):
    """Another process filled the destination while this one staged its folder."""


def check_output_file(path: str | Path, option: str) -> None:
    """Refuse a file destination that could not be written: a folder, or a place under a file
    or in a folder this process may not write to.

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     check_output_file(Path(d) / "new" / "tables.yaml", "--out")   # fine: made on write
    ...     try:
    ...         check_output_file(d, "--out")
    ...     except InputError as e:
    ...         print(e.message)
    is a folder; give a file name
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(str(p), option, "is a folder; give a file name")
    if p.exists() and not os.access(p, os.W_OK):
        raise InputError(str(p), option, "cannot write: the file is read-only")
    _check_writable_ancestor(p, option)


def check_output_folder(path: str | Path, option: str) -> None:
    """Refuse a folder destination that could not be written: a file, or a place under a file
    or in a folder this process may not write to (the folder itself, and its parent, which a
    staged folder is renamed in)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(str(p), option, "is a file, not a folder")
    if p.is_dir() and not os.access(p, os.W_OK | os.X_OK):
        raise InputError(str(p), option, "cannot write into it (permission denied)")
    real = Path(os.path.realpath(p))
    if real.parent == real:
        raise InputError(str(p), option, "cannot be the root of the file system")
    _check_writable_ancestor(p, option)


def _check_writable_ancestor(p: Path, option: str) -> None:
    ancestor = _existing_ancestor(p)
    if not ancestor.is_dir():
        raise InputError(str(p), option, f"cannot write under {ancestor}: it is a file, "
                                         "not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise InputError(str(p), option, f"cannot write into {ancestor} (permission denied)")


def _existing_ancestor(p: Path) -> Path:
    """The nearest existing folder (or file) above `p`: where anything new under it starts."""
    parent = Path(os.path.abspath(p)).parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


@contextmanager
def staged_folder(dest: str | Path, *, replace: bool) -> Iterator[Path]:
    """Yield an empty staging folder beside `dest`; when the body returns, make it durable and
    move it into place (module docstring). `replace` allows an existing non-empty `dest` to
    be replaced; without it only a missing or empty one is, and `DestinationTaken` says
    another process filled it meanwhile.

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     out = Path(d) / "report"
    ...     with staged_folder(out, replace=False) as stage:
    ...         _ = (stage / "summary.md").write_text("# run 1")
    ...         print(out.exists())
    ...     with staged_folder(out, replace=True) as stage:
    ...         _ = (stage / "summary.md").write_text("# run 2")
    ...     print(out.exists(), (out / "summary.md").read_text(), sorted(os.listdir(d)))
    False
    True # run 2 ['report']
    """
    final = Path(os.path.realpath(dest))
    home = _existing_ancestor(final)
    clean_leftovers(final)
    stage = Path(tempfile.mkdtemp(prefix=f".{final.name}.partial-{os.getpid()}-",
                                  dir=home))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(stage, 0o777 & ~umask)  # mkdtemp makes 0700: an ordinary folder instead
        yield stage
        _move_into_place(stage, final, replace=replace)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


def clean_leftovers(dest: str | Path) -> None:
    """Remove the staging folders that killed processes left beside `dest`; put back a
    previous `dest` that an interrupted two-rename replacement left aside."""
    final = Path(os.path.realpath(dest))
    home = _existing_ancestor(final)
    with contextlib.suppress(OSError):
        for entry in sorted(home.iterdir()):
            m = _LEFTOVER.fullmatch(entry.name)
            if m is None or m["name"] != final.name or _alive(int(m["pid"])):
                continue
            if m["kind"] == "old" and not final.exists():
                os.rename(entry, final)
            else:
                shutil.rmtree(entry, ignore_errors=True)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


def _move_into_place(stage: Path, final: Path, *, replace: bool) -> None:
    _sync_tree(stage)
    final.parent.mkdir(parents=True, exist_ok=True)
    if final.exists() and (replace or not any(final.iterdir())):
        if _exchange(stage, final):
            _sync_dir(final.parent)
            shutil.rmtree(stage, ignore_errors=True)  # the previous content, now here
            return
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-{os.getpid()}-",
                                    dir=final.parent))
        os.rename(final, old)  # onto the empty folder just made
        try:
            os.rename(stage, final)
        except BaseException:
            os.rename(old, final)
            raise
        _sync_dir(final.parent)
        shutil.rmtree(old, ignore_errors=True)
        return
    try:
        os.rename(stage, final)
    except OSError as e:
        if e.errno in (errno.ENOTEMPTY, errno.EEXIST):
            raise DestinationTaken(e.errno, "filled by another process meanwhile",
                                   str(final)) from None
        raise
    _sync_dir(final.parent)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux `renameat2`); False where that is not available."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    fn = getattr(libc, "renameat2", None)
    if fn is None:
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _sync_tree(root: Path) -> None:
    """fsync every file and folder under `root`, so what is moved into place is on disk."""
    for folder, _, files in os.walk(root):
        for name in files:
            fd = os.open(os.path.join(folder, name), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        _sync_dir(Path(folder))


def _sync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
