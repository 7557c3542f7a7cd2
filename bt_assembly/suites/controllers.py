"""The controllers of a suite run: built-in names and declared ``NAME=POLICY[@TREE]``.

Controllers (every controller runs the same seeds):

* ``nominal``: the hybrid controller alone (policy ``none``);
* ``residual``: the shipped shared policy ``policies/shipped/policy.npz`` on the tree it was
  trained on, ``trees/probe/assembly.yaml``;
* ``per_skill``: the shipped per-skill manifest ``policies/shipped/per_skill.yaml`` on
  ``trees/per_skill/assembly.yaml`` (whose leaves say ``residual: skill``);
* ``NAME=POLICY[@TREE]``: any policy file (a compact ``.npz`` or a per-skill ``.yaml``
  manifest), on ``TREE`` if given, else on the suite's tree, reported as ``NAME``. In a suite
  file relative paths are under the resource root; on the command line, under the working
  directory. Expectations may then name ``NAME``. ``NAME=none@TREE`` is the nominal controller
  on another tree (a strategy variant, e.g. ``probe=none@trees/probe/assembly.yaml``);
* ``NAME=adapted:DIR``: an adapted skill folder written by ``bt-assembly adapt``
  (:mod:`bt_assembly.suites.adapted`): its overlay on the tree it was made for, with its
  residual policy when it has one.

A shipped policy that is absent makes its rows skipped with a note (not counted as passes); a
declared ``POLICY`` or ``TREE`` that does not exist is an error. A policy whose models do not
cover the tree's residual leaves (a per-skill manifest on a ``residual: shared`` tree) is an
error before anything runs, not a silent nominal run.

:func:`parse_controllers` validates a controller list (``--controllers``, or a suite's
``controllers:``); errors are one line, with a did-you-mean for unknown names.
:func:`resolve_controller` turns a parsed controller into the ``(policy, tree, note)`` an
episode task carries; :func:`cached_policies` loads a policy spec once per process (every
episode of a worker reuses it).
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bt_assembly.config import did_you_mean
from bt_assembly.errors import ConfigError, PolicyError
from bt_assembly.paths import resource, shipped_policy_tree

CONTROLLERS: tuple[str, ...] = ("nominal", "residual")
"""The controllers a suite runs when it names none."""

BUILTIN_CONTROLLERS: tuple[str, ...] = ("nominal", "residual", "per_skill")
"""Built-in controller names; others are declared as ``NAME=POLICY[@TREE]``."""
NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")
"""What a controller, suite or scenario name may hold: letters, digits, ``_`` and ``-``."""


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of a suite run: a built-in name (``policy`` None) or a declared
    ``NAME=POLICY[@TREE]`` with absolute paths (``tree`` None: the suite's tree)."""

    name: str
    policy: str | None = None
    tree: str | None = None
    adapted: str | None = None
    """An adapted skill folder (``NAME=adapted:DIR``), absolute; None for none."""

    def __str__(self) -> str:
        if self.adapted is not None:
            return f"{self.name}=adapted:{self.adapted}"
        if self.policy is None:
            return self.name
        return f"{self.name}={self.policy}" + (f"@{self.tree}" if self.tree else "")


def _controller_path(value: str, what: str, base: str | os.PathLike[str] | None, where: str,
                     file: str | None, line: int | None) -> str:
    if not value:
        raise ConfigError(f"{what}: empty path", file=file, line=line, field=where)
    path = path_under(value, base)
    if not path.is_file():
        raise ConfigError(f"{what}: file not found: {os.fspath(path)}", file=file, line=line,
                          field=where)
    return os.fspath(path.resolve())


def path_under(value: str, base: str | os.PathLike[str] | None) -> Path:
    """``value`` as a path (``~`` expanded), a relative one taken under ``base`` (default: the
    working directory)."""
    path = Path(value).expanduser()
    if not path.is_absolute():
        path = Path(base if base is not None else os.getcwd()) / path
    return path


def _declared(text: str, base: str | os.PathLike[str] | None, where: str, file: str | None,
              line: int | None) -> ControllerSpec:
    name, _, rest = text.partition("=")
    name, rest = name.strip(), rest.strip()
    if not NAME_RE.match(name):
        raise ConfigError(f"{text!r}: a controller name holds letters, digits, '_' and '-' "
                          "only", file=file, line=line, field=where)
    if name in BUILTIN_CONTROLLERS:
        raise ConfigError(f"{text!r}: {name!r} is a built-in controller; give the policy "
                          "another name", file=file, line=line, field=where)
    # POLICY@TREE: the whole text when it names a file, else the split at the right-most '@'
    # with a file on both sides (paths may hold '@', e.g. a CI workspace 'proj@2').
    policy, at, tree = rest, "", ""
    if rest.startswith("adapted:"):
        return adapted_spec(name, str(path_under(rest[8:].strip(), base)), where, file, line)
    if rest == "none" or rest.startswith("none@"):  # the nominal controller on another tree
        tree = rest[5:].strip()
        return ControllerSpec(name, "none", _controller_path(
            tree, f"{name} tree", base, where, file, line) if tree else None)
    if "@" in rest and not path_under(rest, base).is_file():
        cuts = [i for i, ch in enumerate(rest) if ch == "@"]
        both = [i for i in reversed(cuts) if path_under(rest[:i].strip(), base).is_file()
                and path_under(rest[i + 1:].strip(), base).is_file()]
        i = both[0] if both else cuts[-1]  # none: the errors name the last split's files
        policy, at, tree = rest[:i], "@", rest[i + 1:]
    return ControllerSpec(name, _controller_path(policy.strip(), name, base, where, file, line),
                          _controller_path(tree.strip(), f"{name} tree", base, where, file,
                                           line) if at else None)


def parse_controllers(text: str | Sequence[str | ControllerSpec], where: str = "--controllers",
                      file: str | None = None, line: int | None = None,
                      base: str | os.PathLike[str] | None = None) -> tuple[ControllerSpec, ...]:
    """Validates controllers (a comma-separated string, or a list of strings or already
    parsed specs) and keeps the order.

    Each string is a built-in name (:data:`BUILTIN_CONTROLLERS`) or ``NAME=POLICY[@TREE]``,
    whose paths must exist and are made absolute (relative ones are taken under ``base``, by
    default the working directory)."""
    items = [t.strip() for t in text.split(",")] if isinstance(text, str) else list(text)
    if not items or any(not isinstance(t, (str, ControllerSpec)) or not t for t in items):
        raise ConfigError(f"{text!r}: expected controller names "
                          f"({', '.join(BUILTIN_CONTROLLERS)} or NAME=POLICY[@TREE])",
                          file=file, line=line, field=where)
    out = []
    for t in items:
        if isinstance(t, ControllerSpec):
            out.append(t)
        elif "=" in t:
            out.append(_declared(t, base, where, file, line))
        elif t in BUILTIN_CONTROLLERS:
            out.append(ControllerSpec(t))
        else:
            raise ConfigError(f"unknown controller {t!r}{did_you_mean(t, BUILTIN_CONTROLLERS)} "
                              "(or declare one as NAME=POLICY[@TREE] or NAME=adapted:DIR)",
                              file=file, line=line, field=where)
    names = [c.name for c in out]
    if len(set(names)) != len(names):
        raise ConfigError(f"{text!r}: a controller is named twice", file=file, line=line,
                          field=where)
    return tuple(out)


def adapted_spec(name: str, folder: str, where: str = "--adapted", file: str | None = None,
                 line: int | None = None) -> ControllerSpec:
    """The controller ``name`` of the adapted skill ``folder``
    (:func:`bt_assembly.suites.adapted.load_adapted`; its errors at ``where``)."""
    from bt_assembly.suites.adapted import load_adapted

    try:
        a = load_adapted(folder, where)
    except ConfigError as exc:
        if exc.file is not None:
            raise
        raise ConfigError(exc.reason, file=file, line=line, field=where) from None
    return ControllerSpec(name, a.policy, a.tree, a.folder)


def task_overlays(specs: Sequence[ControllerSpec]) -> dict[str, dict[str, Any]]:
    """The overlay an episode task of each adapted controller carries, by name."""
    from bt_assembly.suites.adapted import load_adapted

    return {c.name: load_adapted(c.adapted).task_overlay() for c in specs
            if c.adapted is not None}


def shipped_policy_path(name: str = "policy.npz") -> str:
    """The shipped policy file ``name`` (``policies/shipped/``; it may be absent)."""
    return os.fspath(resource("policies", "shipped", name))


def per_skill_tree_path() -> str:
    """The tree the shipped per-skill models were trained on (``trees/per_skill``)."""
    return os.fspath(resource("trees", "per_skill", "assembly.yaml"))


def resolve_controller(spec: ControllerSpec,
                       suite_tree: str) -> tuple[str | None, str, str | None]:
    """``(policy, tree, note)`` of a parsed controller: the policy spec for ``load_policies``
    (``"none"`` for the nominal; ``None`` with a ``note`` when a shipped file is absent) and
    the tree it runs on."""
    name = spec.name
    if spec.policy is not None:
        return spec.policy, spec.tree or suite_tree, None
    if name == "nominal":
        return "none", suite_tree, None
    if name in ("residual", "per_skill"):
        path = shipped_policy_path("policy.npz" if name == "residual" else "per_skill.yaml")
        if not os.path.exists(path):
            return None, suite_tree, (f"{name}: {path} not found; {name} rows skipped (not "
                                      "counted as passes)")
        # each shipped policy runs on the tree it was trained on
        tree = per_skill_tree_path() if name == "per_skill" else os.fspath(shipped_policy_tree())
        return path, tree, None
    raise ConfigError(f"unknown controller {name!r}", field="controllers")


_POLICY_CACHE: dict[tuple[str, str], dict[str, Any]] = {}


def cached_policies(spec: str, tree: str) -> dict[str, Any]:
    """The policies of ``spec`` for ``tree``
    (:func:`bt_assembly.learn.policy_select.load_policies`), loaded once per process; a
    missing optional dependency is a :class:`PolicyError`."""
    key = (spec, tree)
    if key not in _POLICY_CACHE:
        from bt_assembly.learn.policy_select import load_policies

        try:
            policies, _ = load_policies(spec, tree)
        except ImportError as exc:
            raise PolicyError(f"cannot load the residual policy {spec}: {exc}") from None
        _POLICY_CACHE[key] = policies
    return _POLICY_CACHE[key]
