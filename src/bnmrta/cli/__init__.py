"""The `bnmrta` command line: the edge of the system, a thin typer layer over the library.

`bnmrta.cli.app` declares the commands; each command's body is a module here (`rates`,
`allocate`, `network`, `train`, `run`, `live`) that turns options into library calls and
prints. Every command turns `InputError` (and table errors) into one line on stderr and exit
code 2.
"""

from bnmrta.cli.app import app, main

__all__ = ["app", "main"]
