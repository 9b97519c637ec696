"""The one error type that the edges turn into a one-line message and exit code 2."""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: names the file (or source) and the field, in one line."""

    def __init__(self, source: str, field: str | None, message: str) -> None:
        self.source = source
        self.field = field
        self.message = message
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {message}")
