"""A Meshcat server on 127.0.0.1 only, in a child process.

meshcat 0.3.2 binds its ZeroMQ socket to 127.0.0.1 but its web server to every
interface (``Application.listen(port)`` with no address). This module runs the
same server with the web side bound to 127.0.0.1 too, on the first free port
from the one asked for; ``python -m absmc.viz.server --port 7000`` starts it and
prints ``zmq_url=...`` and ``web_url=...``. The server stops by itself when the
process that started it is gone.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import io
import os
import selectors
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from urllib.parse import urlsplit

from absmc.viz.errors import ViewerServerError

HOST = "127.0.0.1"
#: Meshcat's default web port.
DEFAULT_PORT = 7000
#: How many ports after the wanted one are tried.
PORT_TRIES = 100
#: Longest wait for the server to report its URLs [s].
START_TIMEOUT = 15.0
#: How often the server checks that the process that started it is still there [s].
ORPHAN_CHECK_S = 1.0


def port_is_free(port: int) -> bool:
    """Whether a TCP server can listen on ``127.0.0.1:port`` now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((HOST, port))
        except OSError:
            return False
    return True


def free_port(port: int) -> int:
    """The first free port in ``port .. port + PORT_TRIES - 1``.

    Raises:
        ViewerServerError: None is free.
    """
    for candidate in range(port, port + PORT_TRIES):
        if port_is_free(candidate):
            return candidate
    raise ViewerServerError(f"no free port in {port}..{port + PORT_TRIES - 1} on {HOST}")


@dataclass
class MeshcatServer:
    """A running local Meshcat server.

    Attributes:
        process: The child process.
        zmq_url: Where Meshcat clients send commands.
        web_url: The viewer page, ``http://127.0.0.1:PORT/static/``.
        port: The web port.
        requested_port: The port asked for (another was used when it was busy).
    """

    process: subprocess.Popen
    zmq_url: str
    web_url: str
    port: int
    requested_port: int

    def close(self) -> None:
        """Stop the server (idempotent)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process.stdout is not None:
            self.process.stdout.close()


def server_command(port: int) -> list[str]:
    """The command line that starts the server on ``port``."""
    return [sys.executable, "-u", "-m", "absmc.viz.server", "--port", str(port)]


def start_server(port: int = DEFAULT_PORT) -> MeshcatServer:
    """Start a Meshcat server on 127.0.0.1, at ``port`` or the next free one.

    The server is stopped when Python exits, or earlier by ``close()``.

    Raises:
        ViewerServerError: It did not start within ``START_TIMEOUT`` seconds.
    """
    log = tempfile.TemporaryFile()
    try:
        process = subprocess.Popen(server_command(port), stdout=subprocess.PIPE, stderr=log,
                                   stdin=subprocess.DEVNULL, start_new_session=True)
    except OSError as exc:
        log.close()
        raise ViewerServerError(f"cannot run the Meshcat server: {exc.strerror}") from None
    try:
        urls = _read_urls(process)
    except BaseException as exc:  # also KeyboardInterrupt: the child must not outlive us
        if process.poll() is None:
            process.kill()
        process.wait()
        process.stdout.close()
        if not isinstance(exc, ViewerServerError):
            raise
        log.seek(0)
        lines = log.read().decode("utf-8", "replace").strip().splitlines()
        raise ViewerServerError(f"{exc} ({lines[-1].strip()})" if lines else str(exc)) from None
    finally:
        log.close()
    server = MeshcatServer(process, urls["zmq_url"], urls["web_url"],
                           port=urlsplit(urls["web_url"]).port,
                           requested_port=port)
    atexit.register(server.close)
    return server


def _read_urls(process: subprocess.Popen) -> dict[str, str]:
    """The ``zmq_url=`` and ``web_url=`` lines the child prints, read unbuffered."""
    fd = process.stdout.fileno()
    text = ""
    deadline = time.monotonic() + START_TIMEOUT
    with selectors.DefaultSelector() as sel:
        sel.register(fd, selectors.EVENT_READ)
        while "web_url=" not in text or not text.endswith("\n"):
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not sel.select(timeout=remaining):
                raise ViewerServerError(f"the Meshcat server did not start in {START_TIMEOUT:g} s")
            chunk = os.read(fd, 4096)
            if not chunk:
                process.wait()
                raise ViewerServerError(
                    f"the Meshcat server exited with code {process.returncode}")
            text += chunk.decode("utf-8", "replace")
    urls = dict(line.partition("=")[::2] for line in text.splitlines() if "=" in line)
    return {key: urls[key] for key in ("zmq_url", "web_url")}


def connect(server: MeshcatServer):
    """A ``meshcat.Visualizer`` talking to ``server`` (without meshcat's URL banner)."""
    import meshcat

    with contextlib.redirect_stdout(io.StringIO()):
        return meshcat.Visualizer(zmq_url=server.zmq_url)


def main(argv: list[str] | None = None) -> None:
    """Run the server until interrupted (the child process's entry point)."""
    import tornado.ioloop
    import tornado.web
    from meshcat.servers.zmqserver import (
        VIEWER_HTML,
        VIEWER_ROOT,
        StaticFileHandlerNoCache,
        WebSocketHandler,
        ZMQWebSocketBridge,
    )

    class LoopbackApplication(tornado.web.Application):
        def listen(self, port, address=HOST, **kwargs):
            return super().listen(port, address=HOST, **kwargs)

    class LoopbackBridge(ZMQWebSocketBridge):
        def make_app(self):
            return LoopbackApplication([
                (r"/static/(.*)", StaticFileHandlerNoCache,
                 {"path": VIEWER_ROOT, "default_filename": VIEWER_HTML}),
                (r"/", WebSocketHandler, {"bridge": self}),
            ])

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=int, default=DEFAULT_PORT)
    args = parser.parse_args(argv)
    bridge = LoopbackBridge(host=HOST, port=free_port(args.port))
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    parent = os.getppid()

    def stop_when_orphaned():  # the parent died without stopping us (e.g. SIGKILL)
        if os.getppid() != parent:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(stop_when_orphaned, 1000 * ORPHAN_CHECK_S).start()
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()


if __name__ == "__main__":
    main()
