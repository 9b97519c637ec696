"""The one error type that the edges turn into a one-line message and exit code 2, and the
warnings about input that loads but cannot do what it says (the CLI prints each as one
`warning:` line)."""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: names the file (or source) and the field, in one line."""

    def __init__(self, source: str, field: str | None, message: str) -> None:
        self.source = source
        self.field = field
        self.message = message
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {message}")


class InputWarning(UserWarning):
    """Input that is valid but surely not what was meant; the message names file and field."""


class UnstaffableTaskWarning(InputWarning):
    """A task that needs more robots (or more robots with its skills) than the mission has, so
    no allocation can ever staff it (`load_mission(..., strict=True)` makes it an error)."""


class UnusedTablesWarning(InputWarning):
    """Tables of a table set that a mission can never use (a K table for a skill it lacks)."""
