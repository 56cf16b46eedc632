"""Errors of the viewer, in the absmc hierarchy."""

from __future__ import annotations

from absmc.errors import AbsmcError


class VizError(AbsmcError):
    """A scene cannot be built or shown (bad frame name, nothing to draw)."""


class ViewerServerError(VizError, RuntimeError):
    """The local Meshcat server cannot start or does not answer."""
