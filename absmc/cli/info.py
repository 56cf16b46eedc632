"""``absmc info``: joints, limits, masses and default gains of a robot."""

from __future__ import annotations

import warnings

from absmc.cli.console import _print_warnings
from absmc.cli.options import _load


def _cmd_info(args) -> int:
    from absmc.info import robot_info

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = _load(args)
        text = robot_info(robot)
    _print_warnings(caught)
    print(text)
    return 0
