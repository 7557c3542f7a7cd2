"""The monitor's web page: one self-contained HTML file (template, CSS and JS from
``bt_assembly/data/monitor/``, the data inlined as JSON)."""

from __future__ import annotations

import html
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

ASSETS = Path(__file__).resolve().parent.parent / "data" / "monitor"


@lru_cache(maxsize=1)
def _assets() -> tuple[str, str, str]:
    def read(name: str) -> str:
        return (ASSETS / name).read_text(encoding="utf-8")

    return read("page.html"), read("monitor.css"), read("monitor.js")


def asset_bytes() -> int:
    """Bytes of the page's fixed part (HTML template, CSS and JS), without data."""
    return sum(len(s.encode("utf-8")) for s in _assets())


def _inline_json(data: Any) -> str:
    # Inside <script> only "</" can end the element early; JSON allows "<\/" for it.
    text = json.dumps(data, separators=(",", ":"), allow_nan=False, ensure_ascii=False)
    return text.replace("</", "<\\/").replace("\u2028", "\\u2028").replace("\u2029", "\\u2029")


def build_page(data: dict[str, Any], title: str = "bt-assembly monitor") -> str:
    """The page for ``data`` (:mod:`bt_assembly.monitor.model`'s object, or ``{"error": msg}``
    for a page that shows only that message)."""
    template, css, js = _assets()
    parts = {"__TITLE__": html.escape(title), "__CSS__": css, "__DATA__": _inline_json(data),
             "__JS__": js}
    out = template
    for key in ("__TITLE__", "__CSS__", "__JS__"):
        out = out.replace(key, parts[key])
    return out.replace("__DATA__", parts["__DATA__"])  # last: the data may hold any text


def error_page(message: str, title: str = "bt-assembly monitor: error") -> str:
    """A page that shows ``message`` (e.g. a malformed log's one-line error)."""
    return build_page({"error": message}, title)
