"""Atomic file writes: results and checkpoints are never seen half-written."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO


def atomic_write(path: str | os.PathLike[str], write: Callable[[BinaryIO], Any]) -> Path:
    """Calls ``write(fh)`` on ``<path>.tmp``, fsyncs and renames it over ``path``; on an
    error the temporary file is removed and ``path`` is untouched."""
    path = Path(path)
    tmp = Path(f"{path}.tmp")
    try:
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Writes ``text`` as UTF-8 to ``path`` atomically (:func:`atomic_write`); returns ``path``."""
    data = text.encode("utf-8")
    return atomic_write(path, lambda fh: fh.write(data))
