"""`python -m bnmrta.cli ...`, the same as the `bnmrta` command."""

from bnmrta.cli.app import main

main()
