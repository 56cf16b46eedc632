"""``python -m absmc.cli``: the ``absmc`` command."""

from absmc.cli import run

if __name__ == "__main__":
    run()
