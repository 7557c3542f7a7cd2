"""The explicit node registry: YAML ``type:`` names -> behaviour classes.

Every node type a tree file may name is registered here with :func:`register`; nothing is
discovered by import magic or by class name. A registered class declares

* ``PARAMS`` -- a tuple of :class:`~bt_assembly.config.Param`, validated by the loader with
  :func:`~bt_assembly.config.check_params` before the class is constructed;
* ``ROLE`` -- one of :data:`ROLES`. It decides where the type may appear and how the loader
  constructs it:

  ``condition``  ``cls(name=..., **params)``; a leaf with ``evaluate() -> (holds, message)``;
                 allowed in ``pre``/``post``/``invariants``/``when`` and composite children.
  ``action``     ``cls(name=..., **params)``; a leaf that moves the robot.
  ``skill``      ``cls(name=..., **params)``; a ready-made subtree, allowed wherever an
                 action is.
  ``composite``  ``cls(name=..., children=[...], **params)``.
  ``decorator``  ``cls(name=..., child=..., **params)``.

A composite class may also set ``CHILDREN = (min, max)`` (``max`` ``None``: unbounded; default
``(1, None)``) with ``CHILD_NAMES`` naming them in messages, provide a classmethod
``from_children(name, children, **params)`` used instead of ``cls(...)``, or set
``BRANCHES = True`` when its children are ``when``/``do``/``else`` branches; it is then built
as ``cls(name=..., branches=[(condition, node), ...], otherwise=node_or_None, **params)``
(see :class:`~bt_assembly.skills.composites.Choose`).

Each built-in module registers its types when imported; :func:`load_builtin_types` imports
all of them (:data:`BUILTIN_MODULES`), and the loader calls it before building a tree.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, TypeVar

from bt_assembly.config import Param, did_you_mean
from bt_assembly.errors import ConfigError

ROLES: tuple[str, ...] = ("condition", "action", "decorator", "composite", "skill")

T = TypeVar("T", bound=type)

BUILTIN_MODULES: tuple[str, ...] = (
    "bt_assembly.skills.composites",
    "bt_assembly.skills.decorators",
    "bt_assembly.skills.conditions",
    "bt_assembly.skills.motion_leaves",
    "bt_assembly.skills.touch",
    "bt_assembly.skills.tilt_probe",
    "bt_assembly.skills.entrance",
    "bt_assembly.skills.push",
)

_TYPES: dict[str, type] = {}


def load_builtin_types() -> None:
    """Imports every module of :data:`BUILTIN_MODULES` that exists (each registers its node
    types on import; importing twice does nothing)."""
    for name in BUILTIN_MODULES:
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise


def register(type_name: str) -> Callable[[T], T]:
    """Class decorator registering ``cls`` under ``type_name``.

    Raises :class:`ValueError` for a name already taken, a missing or bad ``ROLE``, or a
    ``PARAMS`` that is not a tuple of :class:`~bt_assembly.config.Param`.
    """
    if not isinstance(type_name, str) or not type_name.isidentifier():
        raise ValueError(f"node type name must be an identifier, got {type_name!r}")

    def decorate(cls: T) -> T:
        if type_name in _TYPES:
            other = _TYPES[type_name]
            raise ValueError(f"node type {type_name!r} is already registered "
                             f"({other.__module__}.{other.__qualname__})")
        role = getattr(cls, "ROLE", None)
        if role not in ROLES:
            raise ValueError(f"{cls.__qualname__}.ROLE must be one of {', '.join(ROLES)}, "
                             f"got {role!r}")
        params = getattr(cls, "PARAMS", None)
        if not isinstance(params, tuple) or not all(isinstance(p, Param) for p in params):
            raise ValueError(f"{cls.__qualname__}.PARAMS must be a tuple of Param")
        names = [p.name for p in params]
        if len(set(names)) != len(names):
            raise ValueError(f"{cls.__qualname__}.PARAMS declares a name twice: {names}")
        if role == "condition" and not callable(getattr(cls, "evaluate", None)):
            raise ValueError(f"{cls.__qualname__} has ROLE 'condition' but no evaluate()")
        _TYPES[type_name] = cls
        return cls

    return decorate


def unregister(type_name: str) -> None:
    """Removes a registration (tests register scripted node types and remove them again)."""
    if type_name not in _TYPES:
        raise KeyError(f"node type {type_name!r} is not registered")
    del _TYPES[type_name]


def get(type_name: Any, file: str | None = None, path: str | None = None,
        line: int | None = None) -> type:
    """The class registered as ``type_name``.

    Raises :class:`ConfigError` ``<file>:<line>: <path>: unknown node type 'Algn' (did you
    mean 'Align'?)``.
    """
    if not isinstance(type_name, str):
        raise ConfigError(f"node type must be a string, got {type_name!r}", file=file,
                          line=line, field=path)
    try:
        return _TYPES[type_name]
    except KeyError:
        raise ConfigError(f"unknown node type {type_name!r}{did_you_mean(type_name, _TYPES)}",
                          file=file, line=line, field=path) from None


def is_registered(type_name: str) -> bool:
    """Whether a node type is registered as ``type_name``."""
    return type_name in _TYPES


def types(role: str | None = None) -> list[str]:
    """Registered type names (sorted), optionally only those of one ``role``."""
    if role is not None and role not in ROLES:
        raise ValueError(f"role must be one of {', '.join(ROLES)}, got {role!r}")
    return sorted(n for n, c in _TYPES.items() if role is None or c.ROLE == role)  # type: ignore[attr-defined]


def role_of(type_name: str) -> str:
    """The ``ROLE`` of the type registered as ``type_name`` (:data:`ROLES`); an unknown name is
    :func:`get`'s :class:`ConfigError`."""
    return str(get(type_name).ROLE)  # type: ignore[attr-defined]


def _default_text(p: Param) -> str:
    if p.required:
        return "(required)"
    if isinstance(p.default, tuple):
        return "[" + ", ".join(f"{x:g}" if isinstance(x, float) else repr(x)
                               for x in p.default) + "]"
    if isinstance(p.default, float):
        return f"{p.default:g}"
    if isinstance(p.default, bool):
        return "true" if p.default else "false"
    return repr(p.default)


def _range_text(p: Param) -> str:
    if p.choices:
        return p.range_text()
    if p.kind in ("float", "int", "vec", "range") and (p.lo is not None or p.hi is not None):
        return p.range_text()
    return ""


def describe(type_name: str) -> str:
    """A multi-line description: the type, its role, its class doc line and its parameters
    (name, kind, default, range, doc), one per line."""
    cls = get(type_name)
    doc = (cls.__doc__ or "").strip().splitlines()
    head = f"{type_name} ({cls.ROLE})"  # type: ignore[attr-defined]
    lines = [f"{head}: {doc[0]}" if doc else head]
    params: tuple[Param, ...] = cls.PARAMS  # type: ignore[attr-defined]
    if not params:
        lines.append("  (no parameters)")
    for p in params:
        kind = f"vec{p.size}" if p.kind == "vec" and p.size else p.kind
        rng = _range_text(p)
        parts = [f"  {p.name}", kind, f"default {_default_text(p)}"]
        if rng:
            parts.append(rng)
        text = "  ".join(parts)
        lines.append(f"{text}  -- {p.doc}" if p.doc else text)
    return "\n".join(lines)
