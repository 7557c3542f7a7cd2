"""The definitions a tree file provides: its named conditions, skills and parameter sets,
includes followed.

:func:`collect` reads a tree file's ``conditions:``, ``skills:`` and ``param_sets:`` (and
those of every file it includes, relative paths under the including file) into a :class:`Library` of
:class:`Definition` entries, each remembering the file and line it came from; the node
mappings themselves are built later (:mod:`bt_assembly.skills.tree_builder`). Refused with a
one-line :class:`~bt_assembly.errors.ConfigError`: an unknown top-level key, a malformed
include list, a missing include, an include cycle, a bad or twice-defined name. The file
format: :mod:`bt_assembly.skills.loader`; its keys are declared in
:mod:`bt_assembly.skills.tree_format`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from bt_assembly.config import did_you_mean, line_of, load_yaml
from bt_assembly.errors import ConfigError
from bt_assembly.skills.tree_format import FILE, TOP_KEYS, Key, fits


def what_of(value: Any) -> str:
    """What ``value`` is, for a message: ``a number 3``, ``a list of 2``, ``nothing (null)``."""
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"a boolean {value!r}"
    if isinstance(value, (int, float)):
        return f"a number {value!r}"
    if isinstance(value, str):
        return f"a string {value!r}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, Mapping):
        return "a mapping"
    return type(value).__name__


def must_be(key: Key, value: Any, file: str, line: int | None, where: str) -> ConfigError:
    """The refusal of a value of the wrong shape for ``key``: "<key> must be <expect>, got
    <what it is>" (:attr:`~bt_assembly.skills.tree_format.Key.expect`)."""
    return ConfigError(f"{key.name} must be {key.expect}, got {what_of(value)}", file=file,
                       line=line, field=where)


@dataclass
class Definition:
    """A named condition or skill: its YAML ``data``, from ``file`` at ``line``."""

    name: str
    data: Any
    file: str
    line: int | None


@dataclass
class Library:
    """The definitions of a tree file and its includes, and every file read."""

    conditions: dict[str, Definition] = field(default_factory=dict)
    skills: dict[str, Definition] = field(default_factory=dict)
    param_sets: dict[str, Definition] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)


def _stores(lib: Library) -> dict[str, dict[str, Definition]]:
    return {"condition definitions": lib.conditions, "skill definitions": lib.skills,
            "param set definitions": lib.param_sets}


def collect(data: Any, file: str, lib: Library, stack: list[tuple[str, str]],
             seen: set[str]) -> None:
    """Reads the definitions of ``data`` (from ``file``) and of its includes into ``lib``."""
    real = os.path.realpath(file)
    seen.add(real)
    lib.files.append(file)
    if data is None:
        return
    if not isinstance(data, Mapping):
        raise ConfigError(f"a tree file is a mapping with keys {', '.join(TOP_KEYS)}; got "
                          f"{what_of(data)}", file=file, line=getattr(data, "line", None))
    for key in data:
        if key not in TOP_KEYS:
            raise ConfigError(f"unknown top-level key {key!r}{did_you_mean(str(key), TOP_KEYS)}",
                              file=file, line=line_of(data, key))
    includes = data.get("include")
    if includes is not None:
        if not fits(FILE.key("include"), includes):
            raise must_be(FILE.key("include"), includes, file, line_of(data, "include"),
                          "include")
        chain = stack + [(real, file)]
        for i, item in enumerate(includes):
            where, line = f"include[{i}]", line_of(includes, i)
            if not isinstance(item, str) or not item.strip():
                raise ConfigError(f"expected a file path, got {what_of(item)}", file=file,
                                  line=line, field=where)
            target = os.path.normpath(os.path.join(os.path.dirname(file), item))
            target_real = os.path.realpath(target)
            if any(target_real == r for r, _ in chain):
                start = next(k for k, (r, _) in enumerate(chain) if r == target_real)
                names = [shown for _, shown in chain[start:]] + [target]
                raise ConfigError(f"include cycle: {' -> '.join(names)}", file=file, line=line,
                                  field=where)
            if target_real in seen:
                continue
            if not os.path.isfile(target):
                raise ConfigError(f"include {item!r}: file not found (looked for {target})",
                                  file=file, line=line, field=where)
            collect(load_yaml(target), target, lib, chain, seen)
    for key in FILE.keys:
        if not key.value.endswith(" definitions"):
            continue
        section, store = key.name, _stores(lib)[key.value]
        block = data.get(section)
        if block is None:
            continue
        if not fits(key, block):
            raise must_be(key, block, file, line_of(data, section), section)
        for name, node in block.items():
            line = line_of(block, name)
            if not isinstance(name, str) or not name or "/" in name:
                raise ConfigError(f"{section[:-1]} name must be a non-empty string without '/', "
                                  f"got {name!r}", file=file, line=line, field=section)
            if name in store:
                prev = store[name]
                raise ConfigError(f"{section[:-1]} {name!r} is defined twice: here and at "
                                  f"{prev.file}:{prev.line}", file=file, line=line,
                                  field=f"{section}/{name}")
            store[name] = Definition(name, node, file, line)
