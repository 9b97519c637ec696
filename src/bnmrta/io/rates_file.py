"""Rate table files, laid out like the thesis's tables (`robot,T1,T3,...`): read bounded in size,
decoded as UTF-8, parsed by `bnmrta.allocation.problem.read_rates_csv` (ASCII decimals only)."""

from __future__ import annotations

from pathlib import Path

from bnmrta.allocation.problem import FloatMatrix, read_rates_csv
from bnmrta.errors import InputError
from bnmrta.io.files import read_text


def read_rates_file(path: str | Path) -> tuple[tuple[str, ...], tuple[str, ...], FloatMatrix]:
    """Robot ids, task ids and the rates of a rate table file; any problem is one `InputError`
    naming the file."""
    text = read_text(path)
    try:
        return read_rates_csv(text)
    except ValueError as e:
        raise InputError(str(path), None, str(e)) from None
