"""``bt-assembly view RUN.jsonl [-o page.html] [--port N] [--open]``: the browser monitor of
a tick log (``run --log``).

With ``-o`` it writes one self-contained HTML file (no network access needed to open it);
without, it serves the page on ``http://127.0.0.1:N/`` until interrupted. A log that is not a
tick log gives the one-line error (``file:line: field: reason``) on stderr and exit 2, and the
page written or served shows the same message instead of a blank page.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading

from bt_assembly.argtypes import int_range
from bt_assembly.errors import ConfigError
from bt_assembly.reader import check_writable

EXIT_OK, EXIT_BAD_INPUT = 0, 2


def cmd_view(args: argparse.Namespace) -> int:
    """``bt-assembly view RUN.jsonl``: writes the page (``-o``) or serves it until Ctrl-C (module
    docstring); 0, or 2 for a log that is not a tick log, an output that cannot be written or a port
    that cannot be bound."""
    from bt_assembly.atomic import atomic_write_text
    from bt_assembly.monitor.model import read_log
    from bt_assembly.monitor.page import build_page, error_page

    if args.output:
        try:
            check_writable(args.output, "-o")
        except ConfigError as exc:
            print(str(exc), file=sys.stderr)
            return EXIT_BAD_INPUT
    title = f"bt-assembly monitor: {os.path.basename(args.log)}"
    rc = EXIT_OK
    try:
        page = build_page(read_log(args.log), title)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        page, rc = error_page(str(exc)), EXIT_BAD_INPUT
    if args.output:
        parent = os.path.dirname(args.output)
        if parent:
            os.makedirs(parent, exist_ok=True)
        atomic_write_text(args.output, page)
        print(f"wrote {args.output} ({len(page.encode('utf-8')) / 1024:.0f} KiB)")
        return rc
    from bt_assembly.monitor.server import MonitorServer

    try:
        server = MonitorServer(page, host=args.host, port=args.port).start()
    except OSError as exc:
        print(f"--port: cannot listen on {args.host}:{args.port}: {exc.strerror or exc} "
              "(choose another, or 0 for a free one)", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"serving {args.log} at {server.url} (Ctrl-C to stop)", flush=True)
    if args.open:
        import webbrowser

        webbrowser.open(server.url)
    try:
        threading.Event().wait()  # until Ctrl-C
    except KeyboardInterrupt:
        pass
    finally:
        server.close(drain_s=0.0)
    return rc


def add_subcommands(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Registers ``view`` (sets ``func``)."""
    p = subparsers.add_parser("view", help="show a tick log in the browser monitor",
                              description="Show a tick log (run --log) as a web page: the "
                                          "tree coloured by status per tick, a timeline, "
                                          "force and pose-error plots, skills and the "
                                          "episode record.")
    p.add_argument("log", metavar="RUN.jsonl", help="tick log (or its .part)")
    p.add_argument("-o", "--output", metavar="PAGE.html",
                   help="write a self-contained page instead of serving it")
    p.add_argument("--port", type=int_range(0, 65535), default=8765, metavar="N",
                   help="port to serve on (default 8765; 0 picks a free one)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--open", action="store_true", help="open the page in the web browser")
    p.set_defaults(func=cmd_view)
