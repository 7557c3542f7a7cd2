"""The one reader for every file the CLI reads, and the check for every file it writes.

Every input file (trees, scenarios, suites, controller gains, training configs, policy
manifests and artefacts, tick logs, eval logs) is read through :func:`read_bytes`, so each
is refused the same way, before any parsing, with a one-line :class:`ConfigError` in the
project's ``<file>:<line>: <field path>: <reason>`` form:

* **size**: a YAML file over :data:`YAML_MAX_BYTES` (a tree or scenario is a few kilobytes),
  a log over :data:`LOG_MAX_BYTES`, a JSON record over :data:`JSON_MAX_BYTES`, a policy
  artefact over :data:`POLICY_MAX_BYTES` (see :data:`LIMITS`). The size is taken from
  ``stat`` and at most ``limit + 1`` bytes are ever read, so a huge file (or ``/dev/zero``)
  is refused at once;
* **encoding**: text must be UTF-8 (a leading BOM is allowed); the message names the line
  and column of the first bad byte;
* **nesting**: YAML and JSON values nest at most :data:`MAX_DEPTH` levels (the message names
  the path), and YAML aliases may not expand a document beyond
  :data:`~bt_assembly.yaml_reader.MAX_NODES` values nor refer to their own enclosing node, so
  nothing downstream recurses or loops without end.

YAML is parsed by :mod:`bt_assembly.yaml_reader` (line numbers, YAML 1.2 floats, libyaml when
present); JSON here (:func:`read_json`, :func:`json_loads`).

:func:`check_writable` is called for every output path before any work starts, so an hour
of simulation is never lost to an output folder that cannot be written.
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from typing import Any, BinaryIO

from bt_assembly.errors import ConfigError

KiB = 1024
MiB = 1024 * KiB

YAML_MAX_BYTES = 64 * KiB
"""Largest YAML input (the shipped files are at most 4.2 KiB)."""
LOG_MAX_BYTES = 256 * MiB
"""Largest tick log (read line by line; a 16 s episode logs 1.7 MiB, the longest time budget,
600 s, about 65 MiB)."""
EVAL_LOG_MAX_BYTES = 1 * MiB
"""Largest training eval log (one line of about 250 bytes per evaluation: 4000 evaluations)."""
JSON_MAX_BYTES = 1 * MiB
"""Largest single JSON file (``nominal.json``, ``best.json``)."""
EVAL_REPORT_MAX_BYTES = 64 * MiB
"""Largest ``bt-assembly eval`` report (about 0.45 KiB per episode: 600 episodes are 0.27 MiB,
100,000 about 45 MiB)."""
POLICY_MAX_BYTES = 64 * MiB
"""Largest policy artefact (the shipped ones are 0.35 MiB)."""
MAX_DEPTH = 64
"""Deepest nesting of YAML/JSON values (the shipped trees nest 13 levels)."""

LIMITS: dict[str, int] = {
    "tick log": LOG_MAX_BYTES,
    "eval log": EVAL_LOG_MAX_BYTES,
    "JSON file": JSON_MAX_BYTES,
    "eval report": EVAL_REPORT_MAX_BYTES,
    "policy": POLICY_MAX_BYTES,
}
"""Size limit by kind of input (``what``); every other kind is YAML (:data:`YAML_MAX_BYTES`)."""


def limit_for(what: str) -> int:
    """The size limit in bytes of an input of kind ``what``."""
    return LIMITS.get(what, YAML_MAX_BYTES)


def _size_text(n: int) -> str:
    if n >= MiB:
        return f"{n / MiB:.1f} MiB"
    if n >= KiB:
        return f"{n / KiB:.1f} KiB"
    return f"{n} bytes"


def _a(what: str) -> str:
    return f"{'an' if what[:1].lower() in 'aeiou' else 'a'} {what}"


def _too_big(what: str, limit: int, size: int | None) -> str:
    lim = _size_text(limit)
    if size is None:
        got = f"more than {lim}"
    else:
        got = _size_text(size)
        if got == lim:  # just over: the rounded sizes read the same
            got, lim = f"{size} bytes", f"{limit} bytes"
    return f"too large for {_a(what)}: {got} (the limit is {lim}; is this the right file?)"


def _open_checked(p: str, what: str, limit: int) -> BinaryIO:
    """``p`` opened for binary reading, refused when missing, unreadable, a folder, or (a
    regular file) over ``limit`` bytes."""
    try:
        fh = open(p, "rb")  # closed by the caller
    except FileNotFoundError:
        raise ConfigError("file not found", file=p) from None
    except IsADirectoryError:
        raise ConfigError(f"is a folder, not {_a(what)}", file=p) from None
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror or exc}", file=p) from None
    try:
        st = os.fstat(fh.fileno())
        if stat.S_ISDIR(st.st_mode):
            raise ConfigError(f"is a folder, not {_a(what)}", file=p)
        if stat.S_ISREG(st.st_mode) and st.st_size > limit:
            raise ConfigError(_too_big(what, limit, st.st_size), file=p)
    except BaseException:
        fh.close()
        raise
    return fh


def read_bytes(path: str | os.PathLike[str], what: str = "YAML file",
               limit: int | None = None) -> bytes:
    """The bytes of ``path`` (a file of kind ``what``), refused with a one-line
    :class:`ConfigError` when missing, unreadable, a folder, or over the size limit (at most
    ``limit + 1`` bytes are read, so a pipe or device cannot make it hang)."""
    p = os.fspath(path)
    limit = limit_for(what) if limit is None else limit
    with _open_checked(p, what, limit) as fh:
        try:
            data = fh.read(limit + 1)
        except OSError as exc:
            raise ConfigError(f"cannot read: {exc.strerror or exc}", file=p) from None
    if len(data) > limit:
        raise ConfigError(_too_big(what, limit, None), file=p)
    return data


def decode_text(data: bytes, file: str, what: str = "YAML file") -> str:
    """``data`` as UTF-8 text (a leading BOM dropped); a bad byte raises a
    :class:`ConfigError` naming its line and column."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ConfigError(f"not UTF-8 text: byte 0x{data[exc.start]:02x} at column {col} "
                          f"(save the {what} as UTF-8)", file=file, line=line) from None
    return text[1:] if text.startswith("\ufeff") else text


def read_text(path: str | os.PathLike[str], what: str = "YAML file",
              limit: int | None = None) -> str:
    """The UTF-8 text of ``path`` (see :func:`read_bytes` and :func:`decode_text`)."""
    p = os.fspath(path)
    return decode_text(read_bytes(p, what, limit), p, what)


def iter_lines(path: str | os.PathLike[str], what: str = "tick log",
               limit: int | None = None) -> Iterator[tuple[int, str]]:
    """``(line number, line)`` for each line of the UTF-8 text file ``path``, read one at a
    time (so a bad first line of a large log is refused at once); each line keeps its
    ``\\n``, so only a last line cut off mid-write lacks it. The checks of :func:`read_bytes`
    come first; a line that is not UTF-8 raises a :class:`ConfigError` naming it."""
    p = os.fspath(path)
    limit = limit_for(what) if limit is None else limit
    with _open_checked(p, what, limit) as fh:
        total = 0
        for i, raw in enumerate(fh, start=1):
            total += len(raw)
            if total > limit:  # grew since the check, or not a regular file
                raise ConfigError(_too_big(what, limit, None), file=p)
            try:
                yield i, raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise ConfigError(f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at column "
                                  f"{exc.start + 1} (save the {what} as UTF-8)", file=p,
                                  line=i) from None

# --- JSON ---------------------------------------------------------------------------------

def json_depth_error(value: Any, max_depth: int = MAX_DEPTH) -> str | None:
    """The path of the first value nested deeper than ``max_depth``, or ``None``."""
    stack: list[tuple[Any, int, str]] = [(value, 1, "")]
    while stack:
        v, depth, where = stack.pop()
        if depth > max_depth:
            return where or "(top)"
        if isinstance(v, Mapping):
            stack.extend((c, depth + 1, f"{where}.{k}".lstrip(".")) for k, c in v.items())
        elif isinstance(v, Sequence) and not isinstance(v, str):
            stack.extend((c, depth + 1, f"{where}[{i}]") for i, c in enumerate(v))
    return None


def json_loads(text: str | bytes, file: str, line: int | None = None,
               max_depth: int = MAX_DEPTH) -> Any:
    """``json.loads`` with a nesting limit (a :class:`ConfigError` naming file and line);
    malformed JSON raises ``json.JSONDecodeError`` as ``json.loads`` does, so callers keep their
    own torn-line handling. A tick log's header nests two levels per tree level, so its reader
    passes a larger ``max_depth``."""
    try:
        value = json.loads(text)
    except RecursionError:
        raise ConfigError(f"nested deeper than {max_depth} levels", file=file,
                          line=line) from None
    where = json_depth_error(value, max_depth)
    if where is not None:
        short = where if len(where) <= 60 else where[:40] + "..." + where[-17:]
        raise ConfigError(f"nested deeper than {max_depth} levels", file=file, line=line,
                          field=short)
    return value


def read_json(path: str | os.PathLike[str], what: str = "JSON file") -> Any:
    """One JSON document from ``path`` (size, UTF-8, syntax, nesting): a one-line
    :class:`ConfigError` for any problem."""
    p = os.fspath(path)
    text = read_text(p, what)
    try:
        return json_loads(text, p)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"not JSON: {exc.msg}", file=p, line=exc.lineno) from None


# --- outputs ------------------------------------------------------------------------------

def check_writable(path: str | os.PathLike[str], flag: str, *, folder: bool = False,
                   make_parents: bool = True) -> None:
    """Checks that the output ``path`` given as ``flag`` (a file, or with ``folder`` a
    folder) can be written, before any work starts: raises a one-line :class:`ConfigError`
    (``<path>: <flag>: <reason>``) when it is a folder where a file is wanted (or the
    reverse), lies under a regular file, is in a folder that cannot be written, or (without
    ``make_parents``, for writers that do not create folders) is in a missing folder.
    Nothing is left behind: the test file written into the folder is removed."""
    p = os.fspath(path)
    full = os.path.abspath(p)

    def fail(reason: str) -> ConfigError:
        return ConfigError(reason, file=p, field=flag)

    if folder:
        if os.path.exists(full) and not os.path.isdir(full):
            raise fail("is a file, not a folder")
        target = full
    else:
        if os.path.isdir(full):
            raise fail("is a folder, not a file")
        if os.path.exists(full) and not os.access(full, os.W_OK):
            raise fail("the file exists and is read-only")
        target = os.path.dirname(full)
    existing = target
    while not os.path.exists(existing):
        parent = os.path.dirname(existing)
        if parent == existing:
            break
        existing = parent
    if existing != target and not make_parents:
        raise fail(f"the folder {os.path.dirname(p) or '.'} does not exist")
    if not os.path.isdir(existing):
        raise fail(f"{existing} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".bt-assembly-write-test-", dir=existing)
    except OSError as exc:
        raise fail(f"cannot write in the folder {existing} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)
