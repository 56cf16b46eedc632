"""The argument types of the ``absmc`` parser: checked numbers, seeds, addresses.

And the cluster flags the sweeps share (montecarlo, tune, bench): :func:`cluster_arguments`.
"""

from __future__ import annotations

import argparse
import math

from absmc.errors import ConfigurationError


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number ≥ 0")
    return value


def _whole_number(text: str, least: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"{text!r} must be a whole number ≥ {least}")
    return value


def _seed(text: str) -> int:
    """A seed NumPy's ``default_rng`` takes: a whole number ≥ 0."""
    return _whole_number(text, 0)


def _non_negative_int(text: str) -> int:
    return _whole_number(text, 0)


def _positive_int(text: str) -> int:
    return _whole_number(text, 1)


def _rate_limit(text: str) -> float:
    """A torque-rate limit [N·m/s]: a finite number > 0, or ``none`` (returned as inf)."""
    if text.strip().lower() == "none":
        return math.inf
    try:
        return _positive_float(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0 or none"
                                         ) from None


def _scheduler(text: str) -> str:
    """A Dask scheduler address, ``tcp://HOST:PORT``."""
    from absmc.montecarlo import scheduler_address

    try:
        return scheduler_address(text)
    except ConfigurationError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def cluster_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``--scheduler`` and ``--workers``: where a sweep's tasks run."""
    p.add_argument("--scheduler", type=_scheduler, default=None, metavar="tcp://HOST:PORT",
                   help="a running Dask scheduler (default: a LocalCluster here)")
    p.add_argument("--workers", type=_positive_int, default=2,
                   help="LocalCluster worker processes (≥ 1)")
