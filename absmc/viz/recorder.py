"""A Meshcat "window" that records the scene instead of sending it to a server.

``meshcat.Visualizer(window=...)`` accepts any object with a ``send(command)``
method. :class:`SceneRecorder` keeps every command, packed as Meshcat's viewer
expects it, so the scene can be written as a self-contained HTML file with no
server, and forwarded unchanged to a live viewer.
"""

from __future__ import annotations

import meshcat
import umsgpack


class _Lowered:
    """A command already lowered to Meshcat's message dict (what ``send`` needs)."""

    def __init__(self, data: dict):
        self.data = data

    def lower(self) -> dict:
        return self.data


class SceneRecorder:
    """Records Meshcat commands in the order they are sent.

    Attributes:
        messages: The lowered command dicts, oldest first.
    """

    def __init__(self):
        self.messages: list[dict] = []

    def send(self, command) -> None:
        """Record one Meshcat command (``SetObject``, ``SetTransform``, ...)."""
        self.messages.append(command.lower())

    @property
    def visualizer(self) -> meshcat.Visualizer:
        """A Meshcat visualizer whose commands land in this recorder."""
        return meshcat.Visualizer(window=self)

    def packed(self) -> list[bytes]:
        """Every command as msgpack bytes, floats in single precision (half the size)."""
        return [umsgpack.packb(m, force_float_precision="single") for m in self.messages]

    def forward(self, window) -> None:
        """Send every recorded command, in order, to a live Meshcat window."""
        for message in self.messages:
            window.send(_Lowered(message))
