"""The `vsloco` command (placeholder until the CLI lands)."""
import sys


def main(argv=None) -> int:
    print("vsloco: not yet implemented", file=sys.stderr)
    return 2
