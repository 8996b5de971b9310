"""A meshcat server bound to loopback only, run as a child process that cannot outlive us.

meshcat 0.3.2's bundled server (``meshcat.servers.zmqserver``) binds its ZeroMQ socket to
127.0.0.1 but its HTTP/websocket server to *every* interface (``app.listen(port)`` without an
address), and the subprocess it starts (``start_new_session=True``) outlives a killed parent.
This module fixes both:

- run as ``python -m ama_pin.viz.meshcat_server``, it is the bundled bridge with the HTTP server
  bound to 127.0.0.1, one extra request ``clients`` (how many browsers are connected, without
  blocking like ``wait``), and a watchdog that exits when the parent process is gone;
- the viewer page (``/static/``) carries the project's additions (:data:`PAGE_SCRIPT`: the time
  slider works from the first click, a heads-up line with time, branch, β and γ), and beside it
  the live plot page ``/ama/plots``, fed over the websocket ``/ama/plots/stream`` with what the
  request ``ama_plot`` carries (JSON messages, kept for pages that connect later);
- :class:`MeshcatServer` starts that process, hands out a connected ``meshcat.Visualizer`` and
  ends the process on exit (normal end, exception, Ctrl-C).

meshcat is imported only inside functions and in the child process.
"""

from __future__ import annotations

import collections
import json
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ama_pin.core.errors import AmaError

LOOPBACK = "127.0.0.1"
_PARENT_POLL_S = 0.5
WEB_DIR = Path(__file__).with_name("web")
PAGE_SCRIPT = WEB_DIR / "hud.js"
PLOTS_PAGE = WEB_DIR / "plots.html"
PLOTS_PATH = "ama/plots"
PLOT_HISTORY_MESSAGES = 2000  # sample batches kept for a plot page that connects later


def with_page_script(html: str) -> str:
    """A meshcat page (served or exported) with :data:`PAGE_SCRIPT` run after the viewer is
    made (inserted before the last ``</body>``)."""
    script = f"<script>\n{PAGE_SCRIPT.read_text(encoding='utf-8')}\n</script>\n"
    at = html.rfind("</body>")
    if at < 0:
        raise ServerError("the meshcat page has no </body> to put the page script before")
    return html[:at] + script + html[at:]


class ServerError(AmaError, RuntimeError):
    """The meshcat server did not start (or answer) as expected."""


def _make_bridge_class():
    """The bundled ZMQWebSocketBridge with a loopback-only HTTP server, a ``clients`` query, the
    page script in the viewer page and the live plot page."""
    import tornado.web
    import tornado.websocket
    from meshcat.servers import zmqserver as zs

    class LoopbackApplication(tornado.web.Application):
        def listen(self, port, address="", **kwargs):  # noqa: ARG002 - address is forced
            return super().listen(port, address=LOOPBACK, **kwargs)

    class ViewerPage(tornado.web.RequestHandler):
        def get(self, _name=None):
            self.set_header("Cache-Control", "no-store")
            html = Path(zs.VIEWER_ROOT, zs.VIEWER_HTML).read_text(encoding="utf-8")
            self.write(with_page_script(html))

    class PlotsPage(tornado.web.RequestHandler):
        def get(self):
            self.set_header("Cache-Control", "no-store")
            self.write(PLOTS_PAGE.read_text(encoding="utf-8"))

    class PlotStream(tornado.websocket.WebSocketHandler):
        def initialize(self, bridge):
            self.bridge = bridge

        def open(self):
            self.bridge.plot_pool.add(self)
            for message in self.bridge.plot_messages():
                self.write_message(message)

        def on_close(self):
            self.bridge.plot_pool.discard(self)

    class LoopbackBridge(zs.ZMQWebSocketBridge):
        def __init__(self, *args, **kwargs):
            self.plot_pool = set()
            self.plot_setup: bytes | None = None
            self.plot_end: bytes | None = None
            self.plot_history = collections.deque(maxlen=PLOT_HISTORY_MESSAGES)
            super().__init__(*args, **kwargs)

        def make_app(self):
            return LoopbackApplication([
                (r"/static/(index\.html)?", ViewerPage),
                (r"/static/(.*)", zs.StaticFileHandlerNoCache,
                 {"path": zs.VIEWER_ROOT, "default_filename": zs.VIEWER_HTML}),
                (rf"/{PLOTS_PATH}/?", PlotsPage),
                (rf"/{PLOTS_PATH}/stream", PlotStream, {"bridge": self}),
                (r"/", zs.WebSocketHandler, {"bridge": self}),
            ])

        def plot_messages(self) -> list[bytes]:
            head = [self.plot_setup] if self.plot_setup is not None else []
            tail = [self.plot_end] if self.plot_end is not None else []
            return head + list(self.plot_history) + tail

        def handle_plot(self, data: bytes) -> None:
            kind = json.loads(data).get("type")
            if kind == "setup":
                self.plot_setup, self.plot_end = data, None
                self.plot_history.clear()
            elif kind == "end":
                self.plot_end = data
            else:
                self.plot_history.append(data)
            text = data.decode("utf-8")
            for socket in list(self.plot_pool):
                socket.write_message(text)

        def handle_zmq(self, frames):
            if frames[0] == b"clients":
                self.zmq_socket.send(str(len(self.websocket_pool)).encode("utf-8"))
            elif frames[0] == b"ama_plot" and len(frames) == 2:
                self.handle_plot(frames[1])
                self.zmq_socket.send(b"ok")
            else:
                super().handle_zmq(frames)

    return LoopbackBridge


def serve(zmq_port: int | None, http_port: int | None, parent_pid: int) -> None:
    """Run the loopback bridge until the parent ``parent_pid`` is gone (child-process side)."""
    import tornado.ioloop

    bridge_cls = _make_bridge_class()
    zmq_url = f"tcp://{LOOPBACK}:{zmq_port}" if zmq_port else None
    bridge = bridge_cls(zmq_url=zmq_url, host=LOOPBACK, port=http_port)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)

    def check_parent():
        if os.getppid() != parent_pid:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(check_parent, _PARENT_POLL_S * 1000).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


@dataclass
class MeshcatServer:
    """Context manager: a loopback meshcat server process and a Visualizer connected to it.

    Args:
        http_port: port of the viewer's web page (None: the first free one from 7000).
        zmq_port: port of the command socket (None: the first free one from 6000).
        start_timeout_s: how long to wait for the server to report its URLs [s].

    Attributes (after ``__enter__``):
        web_url: the viewer's URL (``http://127.0.0.1:PORT/static/``).
        zmq_url: the command socket's URL.
        process: the server process (``subprocess.Popen``).
        visualizer: a ``meshcat.Visualizer`` connected to it.
    """

    http_port: int | None = None
    zmq_port: int | None = None
    start_timeout_s: float = 20.0
    web_url: str = field(default="", init=False)
    zmq_url: str = field(default="", init=False)
    process: subprocess.Popen | None = field(default=None, init=False, repr=False)
    visualizer: Any = field(default=None, init=False, repr=False)

    def __enter__(self) -> "MeshcatServer":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> None:
        """Start the server process and connect a Visualizer (prints nothing)."""
        import meshcat

        args = [sys.executable, "-u", "-m", "ama_pin.viz.meshcat_server",
                "--parent-pid", str(os.getpid())]
        if self.zmq_port:
            args += ["--zmq-port", str(self.zmq_port)]
        if self.http_port:
            args += ["--http-port", str(self.http_port)]
        self.process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        try:
            self.zmq_url = self._read_line("zmq_url")
            self.web_url = self._read_line("web_url")
            self.visualizer = meshcat.Visualizer(window=_connect(self.zmq_url, self.web_url))
        except BaseException:
            self.stop()
            raise

    def _read_line(self, key: str) -> str:
        deadline = time.monotonic() + self.start_timeout_s
        while time.monotonic() < deadline:
            line = self.process.stdout.readline().decode("utf-8").strip()
            if line.startswith(key + "="):
                return line.split("=", 1)[1]
            if not line and self.process.poll() is not None:
                raise ServerError(f"meshcat server exited with status {self.process.returncode} "
                                  f"before reporting its {key}")
        raise ServerError(f"meshcat server did not report its {key} within "
                          f"{self.start_timeout_s} s")

    @property
    def http_port_bound(self) -> int:
        """The HTTP port the server listens on."""
        match = re.search(r":(\d+)/", self.web_url)
        if match is None:
            raise ServerError(f"no port in web URL {self.web_url!r}")
        return int(match.group(1))

    def clients(self) -> int:
        """Number of browsers connected right now."""
        window = self.visualizer.window
        window.zmq_socket.send(b"clients")
        return int(window.zmq_socket.recv().decode("utf-8"))

    @property
    def plots_url(self) -> str:
        """The live plot page's URL (``http://127.0.0.1:PORT/ama/plots``)."""
        return f"http://{LOOPBACK}:{self.http_port_bound}/{PLOTS_PATH}"

    def send_plot(self, message: dict) -> None:
        """Send one JSON message to the plot pages (``type`` "setup", "samples" or "end")."""
        socket = self.visualizer.window.zmq_socket
        socket.send_multipart([b"ama_plot", json.dumps(message, allow_nan=False).encode()])
        socket.recv()

    def wait_for_browser(self, timeout_s: float | None) -> bool:
        """Block until a browser is connected (True) or ``timeout_s`` [s] passed (False).

        ``timeout_s=None`` waits forever."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while self.clients() == 0:
            if deadline is not None and time.monotonic() > deadline:
                return False
            time.sleep(0.1)
        return True

    def stop(self) -> None:
        """End the server process (idempotent, never raises)."""
        if self.visualizer is not None:
            self.visualizer.window.zmq_socket.close(linger=0)
            self.visualizer = None
        proc, self.process = self.process, None
        if proc is None:
            return
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()


def _connect(zmq_url: str, web_url: str):
    """A ``meshcat.visualizer.ViewerWindow`` on a running server (its constructor would print
    the URL and ask the server for it again)."""
    from meshcat.visualizer import ViewerWindow

    window = ViewerWindow.__new__(ViewerWindow)
    window.server_proc = None
    window.zmq_url = zmq_url
    window.web_url = web_url
    window.connect_zmq()
    return window


def main(argv: list[str] | None = None) -> int:
    """Entry point of the child process."""
    import argparse

    parser = argparse.ArgumentParser(description="meshcat server bound to 127.0.0.1")
    parser.add_argument("--zmq-port", type=int, default=None)
    parser.add_argument("--http-port", type=int, default=None)
    parser.add_argument("--parent-pid", type=int, required=True)
    args = parser.parse_args(argv)
    serve(args.zmq_port, args.http_port, args.parent_pid)
    return 0


if __name__ == "__main__":
    sys.exit(main())
