"""Exceptions with messages a user can act on (file, field, value, valid range)."""

from __future__ import annotations


class BtAssemblyError(Exception):
    """Base class of every error this package raises on purpose."""


class ConfigError(BtAssemblyError, ValueError):
    """A YAML file (tree, scenario, controller gains, policy config) is malformed.

    The message is one line: ``<file>:<line>: <field path>: <what is wrong>``.
    """

    def __init__(self, message: str, *, file: str | None = None, line: int | None = None,
                 field: str | None = None) -> None:
        self.file = file
        self.line = line
        self.field = field
        self.reason = message
        where = ""
        if file:
            where = f"{file}:{line}: " if line else f"{file}: "
        if field:
            where += f"{field}: "
        super().__init__(f"{where}{message}")


class ModelNotFoundError(BtAssemblyError, FileNotFoundError):
    """A Menagerie robot model could not be located."""


class PolicyError(BtAssemblyError, ValueError):
    """A policy artefact is missing, corrupt or built for another observation/action shape."""


class SimulationError(BtAssemblyError, RuntimeError):
    """The physics produced NaN/Inf or an instability warning."""
