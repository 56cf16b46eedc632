"""Stop signals: SIGINT, SIGTERM and SIGHUP end a command as Ctrl-C does."""

from __future__ import annotations

import signal
import sys
import threading

#: Signals that stop a command as Ctrl-C does (:class:`_StopSignals`); exit status 128 + n.
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


class _StopSignals:
    """SIGINT, SIGTERM and SIGHUP as :class:`KeyboardInterrupt` while a command runs.

    The handler raises KeyboardInterrupt in the main thread, so the command's ``finally``
    blocks run: the viewer server and the Dask cluster are stopped, and outputs already
    written stay as they are. A signal that comes while a KeyboardInterrupt is being
    handled is only recorded, so it cannot cut that clean-up short. Some libraries swallow
    a KeyboardInterrupt (trimesh's imports catch BaseException): :meth:`check` raises it
    again at absmc's own checkpoints, and :func:`main` reports any recorded signal.
    """

    def __init__(self):
        self.received: list[int] = []
        self._active = False
        self._previous: dict[int, object] = {}

    def __enter__(self) -> _StopSignals:
        self.received.clear()
        self._active = True
        if threading.current_thread() is threading.main_thread():
            for name in STOP_SIGNALS:
                number = getattr(signal, name, None)  # no SIGHUP on Windows
                if number is not None:
                    self._previous[number] = signal.signal(number, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        self._active = False
        for number, handler in self._previous.items():
            if handler is not None:  # None: a handler not set from Python
                signal.signal(number, handler)
        self._previous.clear()

    def _handle(self, signum, frame) -> None:
        self.received.append(signum)
        if not isinstance(sys.exc_info()[1], KeyboardInterrupt):
            raise KeyboardInterrupt

    def check(self) -> None:
        """Raise KeyboardInterrupt if a stop signal came (and was swallowed) in this command."""
        if self._active and self.received:
            raise KeyboardInterrupt


_stop = _StopSignals()
