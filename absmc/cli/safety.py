"""The safety layer (docs/design.md §8.5) that ``absmc track``'s and ``paper``'s flags ask for."""

from __future__ import annotations

import dataclasses
import math

from absmc.errors import ConfigurationError

#: The safety flags, by the :class:`absmc.Safety` field each one sets.
SAFETY_FLAGS = {"torque_rate_limit": "--torque-rate-limit",
                "position_margin": "--position-margin",
                "velocity_limit": "--velocity-guard/--velocity-limit",
                "hold_periods": "--hold-periods"}


def _safety_parts(args) -> dict:
    """The :class:`absmc.Safety` fields the safety flags give (a rate ``none``: ``None``)."""
    parts = {}
    if args.torque_rate_limit is not None:
        rate = args.torque_rate_limit
        parts["torque_rate_limit"] = None if math.isinf(rate) else rate
    if args.position_margin is not None:
        parts["position_margin"] = args.position_margin
    if args.velocity_guard or args.velocity_limit is not None:
        parts["velocity_limit"] = True if args.velocity_guard else args.velocity_limit
    if args.hold_periods is not None:
        parts["hold_periods"] = args.hold_periods
    return parts


def _paper_safety(args):
    """``absmc paper``'s layer: ``None`` unless a flag asks for a part; no effort saturation.

    ``--torque-rate-limit none`` alone asks for nothing (it is the default).
    """
    from absmc.safety import Safety

    parts = {k: v for k, v in _safety_parts(args).items() if v is not None}
    return Safety(effort_limit=False, **parts) if parts else None


def _track_safety(args):
    """``absmc track``'s layer: :data:`absmc.track.DEFAULT_SAFETY` with the flags' parts.

    ``--no-torque-limit`` drops its effort saturation too; ``--no-safety`` drops the layer.

    Raises:
        ConfigurationError: ``--no-safety`` with another safety flag.
    """
    from absmc.track import DEFAULT_SAFETY

    parts = _safety_parts(args)
    if args.no_safety:
        if parts:
            raise ConfigurationError(f"--no-safety turns the safety layer off; drop "
                                     f"{', '.join(SAFETY_FLAGS[k] for k in parts)}")
        return None
    return dataclasses.replace(DEFAULT_SAFETY, effort_limit=not args.no_torque_limit, **parts)
