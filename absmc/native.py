"""Deprecated: moved to :mod:`absmc.compiled.bridge` (docs/design.md §8.3)."""

import warnings

from absmc.compiled import bridge

warnings.warn("absmc.native is deprecated and will be removed; use absmc.compiled.bridge",
              DeprecationWarning, stacklevel=2)


def __getattr__(name: str):
    return getattr(bridge, name)
