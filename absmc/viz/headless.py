"""Screenshots of a local page in headless Chromium, driven over the DevTools pipe.

Chromium's one-shot ``--screenshot --virtual-time-budget`` hangs now and then on a
page that animates (Meshcat redraws every frame), and on a loaded machine it hung
twice in a row. Here Chromium is driven over ``--remote-debugging-pipe`` instead:
open the page, wait for its load event, let it draw a number of real animation
frames, capture. Every wait has a deadline; a hung Chromium is killed and the
attempt repeated.
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

#: Flags for a headless Chromium that renders WebGL in software and touches no network.
HEADLESS_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--host-resolver-rules=MAP * ~NOTFOUND",
)

#: Resolves once the page has drawn ``n`` animation frames.
_FRAMES_JS = ("new Promise(done => { let k = 0; const step = () => "
              "(++k >= {n} ? done(k) : requestAnimationFrame(step)); "
              "requestAnimationFrame(step); })")


class _Timeout(Exception):
    """Chromium did not answer before the attempt's deadline."""


def find_chromium() -> str | None:
    """Path of a Chromium executable (Debian's ``chromium`` package), or ``None``."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class _DevTools:
    """One Chromium process and its DevTools pipe (NUL-separated JSON messages)."""

    def __init__(self, exe: str, profile: str, size: tuple[int, int], deadline: float):
        # the pipe is fd 3 (to Chromium) and fd 4 (from Chromium); sh puts our
        # stdin/stdout there and execs Chromium, so killing the process kills Chromium
        args = [*HEADLESS_FLAGS, "--remote-debugging-pipe", f"--user-data-dir={profile}",
                f"--window-size={size[0]},{size[1]}", "about:blank"]
        self.proc = subprocess.Popen(
            ["sh", "-c", 'exec "$0" "$@" 3<&0 4>&1 0</dev/null 1>/dev/null', exe, *args],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            start_new_session=True)
        self.deadline = deadline
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict] = []

    def _message(self) -> dict:
        while b"\0" not in self._buffer:
            left = self.deadline - time.monotonic()
            if left <= 0 or not select.select([self.proc.stdout], [], [], left)[0]:
                raise _Timeout
            chunk = os.read(self.proc.stdout.fileno(), 1 << 20)
            if not chunk:
                raise _Timeout  # Chromium closed the pipe
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, session: str | None = None, **params) -> dict:
        """Send one command and return its result (events that arrive meanwhile are kept)."""
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        self.proc.stdin.write(json.dumps(message).encode() + b"\0")
        self.proc.stdin.flush()
        while True:
            reply = self._message()
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise _Timeout  # treated as a failed attempt
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method: str, session: str) -> None:
        """Block until the page session emits ``method``."""
        while True:
            if any(e.get("method") == method and e.get("sessionId") == session
                   for e in self.events):
                return
            self.events.append(self._message())

    def close(self, graceful: bool) -> None:
        """Ask Chromium to quit if ``graceful``, then kill its process group (renderers, GPU)."""
        if graceful:
            self.deadline = time.monotonic() + 5.0
            try:
                self.call("Browser.close")
                self.proc.wait(timeout=5.0)
            except (_Timeout, OSError, ValueError, subprocess.TimeoutExpired):
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait()
        self.proc.stdin.close()
        self.proc.stdout.close()


def _attempt(exe: str, url: str, size: tuple[int, int], frames: int, profile: str,
             timeout_s: float) -> bytes:
    browser = _DevTools(exe, profile, size, time.monotonic() + timeout_s)
    done = False
    try:
        target = browser.call("Target.createTarget", url="about:blank")["targetId"]
        session = browser.call("Target.attachToTarget", targetId=target,
                               flatten=True)["sessionId"]
        browser.call("Emulation.setDeviceMetricsOverride", session, width=size[0],
                     height=size[1], deviceScaleFactor=1, mobile=False)
        browser.call("Page.enable", session)
        browser.call("Page.navigate", session, url=url)
        browser.wait_event("Page.loadEventFired", session)
        browser.call("Runtime.evaluate", session, expression=_FRAMES_JS.replace("{n}", str(frames)),
                     awaitPromise=True)
        shot = browser.call("Page.captureScreenshot", session, format="png")
        done = True
        return base64.b64decode(shot["data"])
    finally:
        browser.close(graceful=done)


def screenshot(html, png, *, size=(800, 600), frames: int = 30, profile=None,
               timeout_s: float = 60.0, attempts: int = 3) -> bool:
    """Render a local HTML file in headless Chromium and save a PNG screenshot.

    Args:
        html: Path of the page.
        png: Where the screenshot goes.
        size: Viewport size in pixels.
        frames: Animation frames the page draws after its load event before the capture.
        profile: Chromium profile folder; a fresh temporary one by default.
        timeout_s: Give up on one attempt after this long [s].
        attempts: Attempts before giving up.

    Returns:
        Whether the screenshot was written (``False`` without Chromium).
    """
    exe = find_chromium()
    if exe is None:
        return False
    png = Path(png)
    url = Path(html).resolve().as_uri()
    for _ in range(attempts):
        with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as tmp:
            try:
                data = _attempt(exe, url, tuple(size), frames, str(profile or tmp), timeout_s)
            except (_Timeout, OSError, ValueError, KeyError):
                continue
        png.write_bytes(data)
        return True
    return False
