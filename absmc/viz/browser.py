"""Opening a page in the user's browser, when there is a display and a browser."""

from __future__ import annotations

import os
import sys
import webbrowser


def has_display() -> bool:
    """Whether a graphical browser could show a window here.

    On Linux and other X11/Wayland systems that needs ``DISPLAY`` or
    ``WAYLAND_DISPLAY``; without them :mod:`webbrowser` would fall back to a text
    browser in the terminal, which is worse than printing the address.
    """
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_in_browser(url: str) -> bool:
    """Open ``url`` in a new browser tab; ``False`` when there is no display or browser."""
    if not has_display():
        return False
    try:
        return bool(webbrowser.open(url, new=2))
    except webbrowser.Error:
        return False
