"""What a replay produced, and publishing it: the HTML file, a live server, a browser."""

from __future__ import annotations

import html
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from absmc.errors import OutputError
from absmc.output import write_text
from absmc.viz.browser import open_in_browser
from absmc.viz.errors import ViewerServerError
from absmc.viz.html import static_html
from absmc.viz.recorder import SceneRecorder
from absmc.viz.server import DEFAULT_PORT, MeshcatServer, connect, start_server


def _say(message: str) -> None:
    print(f"absmc.viz: {message}", flush=True)


@dataclass
class ReplayOutput:
    """A Meshcat scene built by :func:`absmc.viz.show` or :func:`absmc.viz.replay`.

    In a notebook, a ``ReplayOutput`` as the last expression of a cell shows the
    scene: the live viewer when there is one, else the self-contained page.

    Attributes:
        scene: The recorded Meshcat commands; ``scene.visualizer`` adds to them.
        title: The page title.
        legend: HTML of the legend box.
        slots: Meshcat paths of the shown robots, e.g. ``("absmc/ndo_absmc",)``; each
            holds ``robot``, ``ghost``, ``path/actual``, ``path/reference`` and ``label``.
        n_frames: Animation frames (0 for a still scene).
        fps: Animation frame rate [1/s] (0 for a still scene).
        duration: Animation length [s].
        skeleton: The robot is drawn as simple shapes (it has no drawable meshes).
        html_path: Where the static page was written, if it was.
        url: The live viewer's address, if there is one.
        visualizer: The live ``meshcat.Visualizer``, if there is one.
        server: The local Meshcat server this output started, if any.
    """

    scene: SceneRecorder
    title: str
    legend: str
    slots: tuple[str, ...]
    n_frames: int
    fps: float
    duration: float
    skeleton: bool
    html_path: Path | None = None
    url: str | None = None
    visualizer: object | None = None
    server: MeshcatServer | None = None

    def to_html(self) -> str:
        """The self-contained page of the scene as it is now."""
        return static_html(self.scene.packed(), title=self.title, legend=self.legend)

    def write_html(self, path: str | os.PathLike) -> Path:
        """Write the page to ``path`` atomically; remember and return the path.

        Raises:
            OutputError: The file cannot be written.
        """
        path = Path(path)
        text = self.to_html()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        write_text(path, text)
        self.html_path = path
        return path

    def close(self) -> None:
        """Stop the local Meshcat server, if this output started one."""
        if self.server is not None:
            self.server.close()
            self.server = None
            self.url = None

    def wait(self, timeout: float | None = None) -> None:
        """Keep a live viewer up until Ctrl-C or ``timeout`` [s], then stop its server."""
        deadline = None if timeout is None else time.monotonic() + timeout
        try:
            while self.server is not None and self.server.process.poll() is None:
                if deadline is not None and time.monotonic() >= deadline:
                    break
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
        finally:
            self.close()

    def __enter__(self) -> ReplayOutput:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _repr_html_(self) -> str:
        if self.url is not None:
            src = f'src="{html.escape(self.url)}"'
        else:
            src = f'srcdoc="{html.escape(self.to_html())}"'
        return (f'<div style="height: 480px; width: 100%; resize: both; overflow: hidden">'
                f'<iframe {src} style="width: 100%; height: 100%; border: none"></iframe></div>')


def publish(out: ReplayOutput, *, html_path=None, live: bool = False,
            open_browser: bool = False, viewer=None, port: int = DEFAULT_PORT) -> ReplayOutput:
    """Write, serve and open ``out`` as asked; faults become one-line messages.

    Args:
        out: The scene.
        html_path: Write the static page here.
        live: Start a Meshcat server on 127.0.0.1 and send the scene to it.
        open_browser: Open the live viewer, else the static page, in a browser.
        viewer: An existing ``meshcat.Visualizer`` to send the scene to (no server
            is started then).
        port: Web port wanted for the live server; the next free one if it is busy.

    Raises:
        OutputError: ``html_path`` cannot be written.
    """
    if html_path is not None:
        path = out.write_html(html_path)
        _say(f"replay written to {path} ({path.stat().st_size / 1e6:.1f} MB)")
    if viewer is not None:
        out.scene.forward(viewer.window)
        out.visualizer, out.url = viewer, viewer.url()
    elif live:
        try:
            out.server = start_server(port)
        except ViewerServerError as exc:
            path = out.html_path or out.write_html(_temporary_html())
            _say(f"{exc}; the replay is in the static file {path}")
        else:
            if out.server.port != port:
                _say(f"port {port} is in use; Meshcat uses port {out.server.port} instead")
            out.visualizer = connect(out.server)
            out.scene.forward(out.visualizer.window)
            out.url = out.server.web_url
            _say(f"live Meshcat viewer at {out.url} (127.0.0.1 only)")
    if open_browser:
        if out.url is None and out.html_path is None:
            out.write_html(_temporary_html())
        target = out.url or out.html_path.resolve().as_uri()
        if not open_in_browser(target):
            where = " or ".join(str(x) for x in (out.url, out.html_path) if x is not None)
            _say(f"no display or browser here; open {where} yourself")
    return out


def _temporary_html() -> Path:
    fd, name = tempfile.mkstemp(prefix="absmc-replay-", suffix=".html")
    os.close(fd)
    return Path(name)
