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


#: Flags for a headless Chromium that renders WebGL in software and touches no network.
HEADLESS_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--host-resolver-rules=MAP * ~NOTFOUND",
)


def find_chromium() -> str | None:
    """Path of a Chromium executable (Debian's ``chromium`` package), or ``None``."""
    import shutil

    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(html, png, *, size=(800, 600), budget_ms: int = 2500, profile=None,
               timeout_s: float = 120.0) -> bool:
    """Render a local HTML file in headless Chromium and save a PNG screenshot.

    Args:
        html: Path of the page.
        png: Where the screenshot goes.
        size: Window size in pixels.
        budget_ms: Virtual time the page gets to load and draw [ms].
        profile: Chromium profile folder; a fresh temporary one by default.
        timeout_s: Give up on one attempt after this long [s] (two attempts).

    Returns:
        Whether the screenshot was written (``False`` without Chromium).
    """
    import subprocess
    import tempfile
    from pathlib import Path

    exe = find_chromium()
    if exe is None:
        return False
    png = Path(png)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [exe, *HEADLESS_FLAGS, f"--user-data-dir={profile or tmp}",
               f"--screenshot={png.resolve()}", f"--window-size={size[0]},{size[1]}",
               f"--virtual-time-budget={budget_ms}", Path(html).resolve().as_uri()]
        for _attempt in range(2):  # headless Chromium now and then hangs on a loaded machine
            try:
                subprocess.run(cmd, capture_output=True, timeout=timeout_s, check=False)
                break
            except subprocess.TimeoutExpired:
                continue
    return png.exists()
