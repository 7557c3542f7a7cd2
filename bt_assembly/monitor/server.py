"""A local HTTP server for the monitor page: a finished log (``bt-assembly view``) or an
episode live (``bt-assembly run --monitor``).

Routes: ``/`` the page; ``/events`` (live only) a ``text/event-stream`` of the compact ticks
(:mod:`bt_assembly.monitor.model`), sent as JSON lists of the ticks that accumulated over
:data:`BATCH_S`, each event's ``id:`` the index of its last tick, so a reconnecting browser
(``Last-Event-ID``) and a page opened late both get every tick; after the last tick an
``end`` event carries the episode record.

Live, :meth:`LiveMonitor.publish` runs on the episode's thread after every tree tick: it
snapshots the statuses, feedback and values straight into the compact form and appends it;
the streaming threads serialise each tick once, off the episode's thread, and it never
blocks on a browser. Each browser is
served on its own daemon thread, and a browser that closes only ends its thread (a broken
pipe is expected there), so the run never notices.

The server binds to ``127.0.0.1`` unless told otherwise.
"""

from __future__ import annotations

import json
import sys
import threading
import time
import warnings
from collections.abc import Callable, Mapping
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from py_trees.common import Status

from bt_assembly.monitor.model import STATUS_CODES, Encoder
from bt_assembly.monitor.page import build_page
from bt_assembly.skills.ticklog import jsonable

_CODES = {Status[name]: code for name, code in STATUS_CODES.items()}
HEARTBEAT_S = 10.0
BATCH_S = 0.1
"""A stream sends what accumulated in this long as one event (a JSON list of ticks): a 40 Hz
tree ticking several times faster than real time would otherwise cost the browser one event
and one parse per tick."""


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True
    block_on_close = False

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A browser that drops its connection is normal here: no traceback for it; any other
        error is one line on stderr, and the server goes on."""
        exc = sys.exc_info()[1]
        if isinstance(exc, (ConnectionError, TimeoutError)):
            return
        print(f"monitor: request from {client_address[0]} failed: {exc!r}", file=sys.stderr)


class MonitorServer:
    """Serves one page on ``host:port`` (port 0: a free one, see :attr:`url`), and the
    event stream of :meth:`append`-ed ticks."""

    def __init__(self, page: str, *, host: str = "127.0.0.1", port: int = 0,
                 live: bool = False,
                 prepare: Callable[[Any], Any] | None = None) -> None:
        self._page = page.encode("utf-8")
        self._prepare = prepare
        self.live = live
        self._lines: list[Any] = []  # ticks as appended (JSON texts or JSON-safe objects)
        self._json: list[str] = []  # their serialisations, filled by the streams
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
        """``http://HOST:PORT/`` of the page (the bound port, also when 0 was asked for)."""
        host, port = self._httpd.server_address[:2]
        return f"http://{host!s}:{port}/"

    def start(self) -> MonitorServer:
        """Starts serving on a daemon thread; returns the server."""
        self._thread.start()
        return self

    def append(self, line: Any) -> None:
        """Adds one tick, a JSON text or an object (passed through ``prepare``, made JSON-safe
        by :func:`~bt_assembly.skills.ticklog.jsonable` and serialised later, by the first
        stream that sends it; it must not change after this call), and wakes the streams."""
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
                if self._end is None and not self._closing and i < len(self._lines):
                    time.sleep(BATCH_S)  # let ticks accumulate into one event
                batch = self._serialised(i)
                with self._cond:
                    end = self._end if i + len(batch) >= len(self._lines) else None
                    closing = self._closing
                if batch:
                    i += len(batch)
                    text = f"id: {i - 1}\ndata: [{','.join(batch)}]\n\n"
                    handler.wfile.write(text.encode("utf-8"))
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

    def _serialised(self, i: int) -> list[str]:
        """The JSON texts of ticks ``i...`` appended so far (serialising the new ones)."""
        with self._cond:
            done, n = len(self._json), len(self._lines)
            todo = self._lines[done:n]
        prep = self._prepare or (lambda x: x)
        texts = [x if isinstance(x, str) else json.dumps(jsonable(prep(x)), separators=(",", ":"),
                                                         allow_nan=False) for x in todo]
        with self._cond:
            if len(self._json) == done:
                self._json.extend(texts)
            return self._json[i:n]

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
                 values: Callable[[], Any] | None = None,
                 format_values: Callable[[Any], Mapping[str, Any]] | None = None,
                 meta: Mapping[str, Any] | None = None) -> None:
        from bt_assembly.skills.ticklog import node_paths, tree_structure

        self.root = root
        self.values = values
        self.format_values = format_values
        self._nodes = [n for n, _ in node_paths(root)]
        self._feedback = [""] * len(self._nodes)
        self.encoder = Encoder(tree_structure(root))
        self.ticks = 0
        self.failed = False
        data = self.encoder.model([], source="live", live=True, meta=jsonable(dict(meta or {})))
        self.server = MonitorServer(build_page(data, "bt-assembly monitor (live)"), host=host,
                                    port=port, live=True, prepare=self._prepare)

    @property
    def url(self) -> str:
        """The page's address (:attr:`MonitorServer.url`)."""
        return self.server.url

    def start(self) -> LiveMonitor:
        """Starts serving; returns the monitor."""
        self.server.start()
        return self

    def wait_for_viewer(self, timeout: float | None = None) -> bool:
        """Blocks until a page has opened the event stream (True) or ``timeout`` passed."""
        return self.server.viewer_connected.wait(timeout)

    def _prepare(self, tick: dict[str, Any]) -> dict[str, Any]:
        """A snapshot made ready to serialise (on a stream's thread): values formatted."""
        if self.format_values is not None:
            tick = dict(tick, v=self.format_values(tick["v"]))
        return tick

    def snapshot(self, t: float | None = None) -> dict[str, Any]:
        """The next compact tick from the tree's current statuses, feedback and values: the
        form :meth:`Encoder.encode <bt_assembly.monitor.model.Encoder.encode>` gives for the
        tick log's record of this tick, made directly from the nodes (it runs on the
        episode's thread after every tick, so it is kept cheap: ``v`` is what ``values()``
        returns; ``format_values``, when given, turns it into the values mapping later, on a
        stream's thread, before it is made JSON-safe and serialised)."""
        self.ticks += 1
        codes = _CODES
        s = "".join([codes[n.status] for n in self._nodes])
        fb = [str(m) if m else "" for m in (n.feedback_message for n in self._nodes)]
        prev = self._feedback
        changes = {str(i): m for i, m in enumerate(fb) if m != prev[i]}
        self._feedback = fb
        values = self.values() if self.values is not None else {}
        return {"k": self.ticks, "t": None if t is None else float(t),
                "r": codes[self.root.status], "s": s, "f": changes, "v": values}

    def publish(self, t: float | None = None) -> None:
        """Sends :meth:`snapshot` as the next tick. A failure here (a bug, never a browser's
        doing) warns once and turns the monitor off rather than stopping the episode."""
        if self.failed:
            return
        try:
            self.server.append(self.snapshot(t))
        except Exception as exc:  # noqa: BLE001 - the run must go on without the monitor
            self.failed = True
            warnings.warn(f"monitor: stopped publishing ticks: {exc!r}", RuntimeWarning,
                          stacklevel=2)

    def finish(self, record: Mapping[str, Any] | None) -> None:
        """Ends the live stream with the episode ``record`` (made JSON-safe; ``None``: no
        record)."""
        self.server.end(jsonable(dict(record)) if record is not None else None)

    def close(self) -> None:
        """Stops the server (:meth:`MonitorServer.close`)."""
        self.server.close()
