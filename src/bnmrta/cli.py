"""Command-line interface (filled in by the commands)."""

def main() -> None:
    raise SystemExit(0)
