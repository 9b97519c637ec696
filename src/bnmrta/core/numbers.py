"""Numbers as data files write them: ASCII decimals only.

Python's float() and int() also read other scripts' digits (`float('١٢')` is 12.0), full-width
digits, underscores ('1_0'), 'inf' and 'nan'; `str.isdigit()` is true for '²', which int() then
refuses. None of these is a number in a rate table or a records file, so the CSV readers parse
cells here instead.
"""

from __future__ import annotations

import re

#: `0.5`, `-3`, `.25`, `1e-3`, `+2.` (surrounding blanks are stripped first).
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_WHOLE = re.compile(r"[0-9]+")


def parse_decimal(cell: str) -> float:
    """An ASCII decimal number; ValueError for anything else.

    >>> parse_decimal(" 1e-3 "), parse_decimal(".5")
    (0.001, 0.5)
    >>> parse_decimal("١٢")
    Traceback (most recent call last):
    ValueError: '١٢' is not a decimal number in ASCII digits
    """
    text = cell.strip()
    if not _DECIMAL.fullmatch(text):
        raise ValueError(f"{text!r} is not a decimal number in ASCII digits")
    return float(text)


def parse_whole(cell: str) -> int:
    """A non-negative whole number in ASCII digits; ValueError for anything else ('²', '١')."""
    text = cell.strip()
    if not _WHOLE.fullmatch(text):
        raise ValueError(f"{text!r} is not a whole number in ASCII digits")
    return int(text)
