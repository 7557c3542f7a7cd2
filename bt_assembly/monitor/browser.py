"""Headless Chromium for the monitor's browser tests and benchmarks (Playwright driving the
system's ``chromium``; Playwright's own browser download is not used).

``CHROMIUM`` is ``$BT_ASSEMBLY_CHROMIUM`` or the first of ``chromium``, ``chromium-browser``
found on ``PATH`` (Debian: ``apt-get install chromium``).
"""

from __future__ import annotations

import os
import shutil
from typing import Any

CHROMIUM_ARGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync")


def chromium_path() -> str | None:
    """The Chromium executable to drive, or None when none is installed."""
    env = os.environ.get("BT_ASSEMBLY_CHROMIUM")
    if env:
        return env if os.path.exists(env) else None
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    return None


def missing_reason() -> str | None:
    """Why the browser checks cannot run here (None when they can): only a missing
    Chromium; the ``playwright`` package is a dev dependency, so its absence is an error."""
    if chromium_path() is None:
        return "no chromium executable on PATH (apt-get install chromium)"
    return None


def launch(playwright: Any) -> Any:
    """A headless Chromium browser from a started ``sync_playwright()``."""
    path = chromium_path()
    if path is None:
        raise RuntimeError(missing_reason() or "no chromium")
    return playwright.chromium.launch(executable_path=path, args=list(CHROMIUM_ARGS))
