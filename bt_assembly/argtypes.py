"""Range-checked argument types for the CLI: argparse refuses a value out of range with its
usual one-line ``error: argument --seed: ...`` (exit 2), before any work starts."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from typing import Any

SEED_MAX = 2**63 - 1
"""Largest seed (numpy's generators take any non-negative integer; the suites cap seeds here)."""


def int_range(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type`` for an integer in ``[lo, hi]`` (``hi=None``: no upper bound)."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if hi is None and v < lo:
            raise argparse.ArgumentTypeError(f"{v} is below the minimum {lo}")
        if hi is not None and not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{v} is out of range [{lo}, {hi}]")
        return v

    parse.__name__ = "integer"  # argparse names the type in its messages
    return parse


def float_range(lo: float, hi: float) -> Callable[[str], float]:
    """An argparse ``type`` for a finite number in ``[lo, hi]``."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(v) or v < lo or v > hi:
            raise argparse.ArgumentTypeError(f"{text} is out of range [{lo:g}, {hi:g}]")
        return v

    parse.__name__ = "number"
    return parse


def run_subcommand(command: str, add_subcommands: Callable[[Any], None],
                   argv: list[str] | None = None) -> int:
    """A subcommand module run on its own (``python -m bt_assembly.suites.cli ...``) as
    ``bt-assembly COMMAND ...``: its parser built by ``add_subcommands``, ``argv`` (default:
    the process's arguments) parsed after ``COMMAND``, and a
    :class:`~bt_assembly.errors.BtAssemblyError` printed as one line, exit 2."""
    from bt_assembly.errors import BtAssemblyError

    parser = argparse.ArgumentParser(prog="bt-assembly")
    add_subcommands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args([command, *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args))
    except BtAssemblyError as exc:
        print(f"bt-assembly: error: {exc}", file=sys.stderr)
        return 2
