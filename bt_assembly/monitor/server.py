"""A local HTTP server for the monitor page: a finished log (``bt-assembly view``) or an
episode live (``bt-assembly run --monitor``).

Routes: ``/`` the page; ``/events`` (live only) a ``text/event-stream`` of the compact ticks
(:mod:`bt_assembly.monitor.model`), each with ``id:`` its index, so a reconnecting browser
(``Last-Event-ID``) and a page opened late both get every tick; after the last tick an
``end`` event carries the episode record.

Live, :meth:`LiveMonitor.publish` runs on the episode's thread after every tree tick: it
snapshots the statuses and feedback (the tick log's
:func:`~bt_assembly.skills.ticklog.tick_record`), encodes and serialises them once, appends
the line and wakes the streaming threads; it never blocks on a browser. Each browser is
served on its own daemon thread, and a browser that closes only ends its thread (a broken
pipe is expected there), so the run never notices.

The server binds to ``127.0.0.1`` unless told otherwise.
"""

from __future__ import annotations

import json
import threading
import warnings
from collections.abc import Callable, Mapping
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from bt_assembly.monitor.model import Encoder
from bt_assembly.monitor.page import build_page

HEARTBEAT_S = 10.0


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True
    block_on_close = False


class MonitorServer:
    """Serves one page on ``host:port`` (port 0: a free one, see :attr:`url`), and the
    event stream of :meth:`append`-ed lines."""

    def __init__(self, page: str, *, host: str = "127.0.0.1", port: int = 0,
                 live: bool = False) -> None:
        self._page = page.encode("utf-8")
        self.live = live
        self._lines: list[str] = []
        self._end: str | None = None
        self._closing = False
        self._cond = threading.Condition()
        self.viewers = 0
        self.viewer_connected = threading.Event()
        self._httpd = _Server((host, port), self._handler())
        self._thread = threading.Thread(target=self._httpd.serve_forever,
                                        kwargs={"poll_interval": 0.2},
                                        name="bt-monitor", daemon=True)

    @property
    def url(self) -> str:
        host, port = self._httpd.server_address[:2]
        return f"http://{host!s}:{port}/"

    def start(self) -> MonitorServer:
        self._thread.start()
        return self

    def append(self, line: str) -> None:
        """Adds one serialised event (a JSON text) and wakes the streams."""
        with self._cond:
            self._lines.append(line)
            self._cond.notify_all()

    def end(self, record: Mapping[str, Any] | None) -> None:
        """Ends the stream: each browser gets the ``end`` event with ``record``."""
        with self._cond:
            self._end = json.dumps(record, separators=(",", ":"), default=str)
            self._cond.notify_all()

    def close(self, drain_s: float = 1.0) -> None:
        """Stops serving; streams still sending get up to ``drain_s`` to finish."""
        with self._cond:
            if self._end is None:
                self._end = "null"
            self._cond.notify_all()
            self._cond.wait_for(lambda: self.viewers == 0, timeout=drain_s)
            self._closing = True
            self._cond.notify_all()
        if self._thread.is_alive():
            self._httpd.shutdown()
        self._httpd.server_close()

    def __enter__(self) -> MonitorServer:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _stream(self, handler: BaseHTTPRequestHandler) -> None:
        try:
            start = int(handler.headers.get("Last-Event-ID", "-1")) + 1
        except ValueError:
            start = 0
        handler.send_response(200)
        handler.send_header("Content-Type", "text/event-stream; charset=utf-8")
        handler.send_header("Cache-Control", "no-cache")
        handler.send_header("X-Accel-Buffering", "no")
        handler.end_headers()
        with self._cond:
            self.viewers += 1
        self.viewer_connected.set()
        i = max(start, 0)

        def ready() -> bool:
            return i < len(self._lines) or self._end is not None or self._closing

        try:
            handler.wfile.write(b"retry: 1000\n\n")
            handler.wfile.flush()
            while True:
                with self._cond:
                    self._cond.wait_for(ready, timeout=HEARTBEAT_S)
                    batch = self._lines[i:]
                    end = self._end if i + len(batch) >= len(self._lines) else None
                    closing = self._closing
                if batch:
                    text = "".join(f"id: {i + j}\ndata: {line}\n\n" for j, line in
                                   enumerate(batch))
                    handler.wfile.write(text.encode("utf-8"))
                    i += len(batch)
                elif end is None and not closing:
                    handler.wfile.write(b": keep-alive\n\n")
                if end is not None:
                    handler.wfile.write(f"event: end\ndata: {end}\n\n".encode())
                    handler.wfile.flush()
                    return
                handler.wfile.flush()
                if closing:
                    return
        except (BrokenPipeError, ConnectionResetError, ConnectionAbortedError, TimeoutError):
            return  # the browser went away; the run goes on
        finally:
            with self._cond:
                self.viewers -= 1
                self._cond.notify_all()

    def _handler(self) -> type[BaseHTTPRequestHandler]:
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
                return  # quiet: the run's own output stays readable

            def do_GET(self) -> None:  # noqa: N802 (http.server's name)
                path = self.path.split("?", 1)[0]
                try:
                    if path in ("/", "/index.html"):
                        self.send_response(200)
                        self.send_header("Content-Type", "text/html; charset=utf-8")
                        self.send_header("Content-Length", str(len(server._page)))
                        self.send_header("Cache-Control", "no-store")
                        self.end_headers()
                        self.wfile.write(server._page)
                    elif path == "/events" and server.live:
                        self.close_connection = True
                        server._stream(self)
                    else:
                        body = b"not found\n"
                        self.send_response(404)
                        self.send_header("Content-Type", "text/plain")
                        self.send_header("Content-Length", str(len(body)))
                        self.end_headers()
                        self.wfile.write(body)
                except (BrokenPipeError, ConnectionResetError, ConnectionAbortedError):
                    return

        return Handler


class LiveMonitor:
    """The live page of one tree: call :meth:`publish` after each tick (``t`` simulated
    seconds, ``values`` as the tick log's) and :meth:`finish` with the episode record."""

    def __init__(self, root: Any, *, host: str = "127.0.0.1", port: int = 0,
                 values: Callable[[], Mapping[str, Any]] | None = None,
                 meta: Mapping[str, Any] | None = None) -> None:
        from bt_assembly.skills.ticklog import jsonable, node_paths, tree_structure

        self.root = root
        self.values = values
        self._paths = node_paths(root)
        self.encoder = Encoder(tree_structure(root))
        self.ticks = 0
        self.failed = False
        data = self.encoder.model([], source="live", live=True, meta=jsonable(dict(meta or {})))
        self.server = MonitorServer(build_page(data, "bt-assembly monitor (live)"), host=host,
                                    port=port, live=True)

    @property
    def url(self) -> str:
        return self.server.url

    def start(self) -> LiveMonitor:
        self.server.start()
        return self

    def wait_for_viewer(self, timeout: float | None = None) -> bool:
        """Blocks until a page has opened the event stream (True) or ``timeout`` passed."""
        return self.server.viewer_connected.wait(timeout)

    def publish(self, t: float | None = None) -> None:
        """Sends the tree's current statuses, feedback and values as the next tick. A failure
        here (a bug, never a browser's doing) warns once and turns the monitor off rather
        than stopping the episode."""
        from bt_assembly.skills.ticklog import tick_record

        if self.failed:
            return
        try:
            self.ticks += 1
            values = self.values() if self.values is not None else None
            rec = tick_record(self._paths, self.root, self.ticks, t, values)
            compact = self.encoder.encode(rec)
            self.server.append(json.dumps(compact, separators=(",", ":"), allow_nan=False))
        except Exception as exc:  # noqa: BLE001 - the run must go on without the monitor
            self.failed = True
            warnings.warn(f"monitor: stopped publishing ticks: {exc!r}", RuntimeWarning,
                          stacklevel=2)

    def finish(self, record: Mapping[str, Any] | None) -> None:
        from bt_assembly.skills.ticklog import jsonable

        self.server.end(jsonable(dict(record)) if record is not None else None)

    def close(self) -> None:
        self.server.close()
