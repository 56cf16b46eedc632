"""Command line (placeholder until the paper command lands)."""


def main(argv=None) -> int:
    """Entry point of the ``absmc`` command."""
    raise SystemExit("absmc: the command line is not written yet")
