"""Tree subcommands of ``bt-assembly``: ``validate``, ``render`` and ``replay``.

``bt-assembly validate FILE...``
    Checks each file as the YAML kind it is (:mod:`bt_assembly.validate`: tree, scenario,
    suite, gains, training config, policy manifest); prints ``ok: FILE (KIND)`` per valid file
    and the one-line error (``file:line: field: reason``) on stderr per invalid one (a file of
    no known kind lists the kinds). Exit 0 when all are valid, 2 otherwise.
``bt-assembly render TREE [-o OUT.dot|OUT.svg|OUT.png] [--ascii]``
    Writes the tree's graph (py_trees' ``dot_tree``, the graph ``render_dot_tree`` writes).
    A file with skills but no ``root:`` (a skill library such as ``trees/insert.yaml``) is
    drawn as one diagram of the skills it defines, each expanded as a tree's use of it
    expands it: one skill is the diagram's root; several are subtrees of one root node named
    ``skills of FILE`` (:func:`bt_assembly.skills.loader.load_skills`).
    ``.dot`` needs only pydot. ``.svg``/``.png`` are laid out by Graphviz's ``dot`` program
    when it is installed, else (or with ``--engine python``) by the pure-Python tree layout of
    :mod:`bt_assembly.treelayout`, with the same labels, shapes and colours. ``--ascii`` (the
    default without ``-o``) prints the tree as text.
``bt-assembly replay RUN.jsonl [--delay S]``
    Prints a tick log (``run --log``) tick by tick as trees with statuses and values.

Each ``cmd_*`` takes the parsed ``argparse.Namespace`` and returns the exit code.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from typing import Any

from bt_assembly.argtypes import float_range
from bt_assembly.atomic import atomic_write_text
from bt_assembly.errors import ConfigError
from bt_assembly.reader import check_writable

EXIT_OK, EXIT_BAD_INPUT = 0, 2
RENDER_FORMATS = {".dot": "raw", ".svg": "svg", ".png": "png"}


def cmd_validate(args: argparse.Namespace) -> int:
    """``bt-assembly validate FILE...``: ``ok: FILE (KIND)`` per valid file, the one-line error per
    invalid one; 0 when all are valid, else 2."""
    from bt_assembly.validate import validate_any

    rc = EXIT_OK
    for path in args.files:
        try:
            kind = validate_any(path)
        except ConfigError as exc:
            print(str(exc), file=sys.stderr)
            rc = EXIT_BAD_INPUT
        else:
            print(f"ok: {path} ({kind})")
    return rc


def _text_tree(root: Any) -> str:
    import py_trees

    if py_trees.console.has_unicode():
        return str(py_trees.display.unicode_tree(root))
    return str(py_trees.display.ascii_tree(root))


def cmd_render(args: argparse.Namespace) -> int:
    """``bt-assembly render TREE``: the tree as text, ``.dot``, ``.svg`` or ``.png`` (module
    docstring); 0 when written, 2 for a bad tree, an unknown format, ``--engine graphviz``
    without Graphviz, an output that cannot be written or a failed rendering."""
    import py_trees

    from bt_assembly.skills.loader import load_skills

    try:
        tree = load_skills(args.tree)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    out = args.output
    if args.ascii or not out:
        sys.stdout.write(_text_tree(tree.root))
    if not out:
        return EXIT_OK
    ext = os.path.splitext(out)[1].lower()
    fmt = RENDER_FORMATS.get(ext)
    if fmt is None:
        print(f"{out}: unsupported output format {ext or '(none)'!r} (use .dot, .svg or .png)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    engine = getattr(args, "engine", "auto")
    if engine == "auto":
        engine = "graphviz" if fmt == "raw" or shutil.which("dot") is not None else "python"
    if engine == "graphviz" and fmt != "raw" and shutil.which("dot") is None:
        print(f"{out}: --engine graphviz needs Graphviz's 'dot' program, which is not "
              f"installed: apt-get install graphviz (or use --engine python)", file=sys.stderr)
        return EXIT_BAD_INPUT
    graph = py_trees.display.dot_tree(tree.root,
                                      collapse_decorators=args.collapse_decorators,
                                      with_qualified_names=args.qualified_names)
    try:
        check_writable(out, "-o")
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    parent = os.path.dirname(out)
    if parent:
        os.makedirs(parent, exist_ok=True)
    try:
        if engine == "python" and fmt != "raw":
            from bt_assembly import treelayout

            lay = treelayout.layout(treelayout.from_dot(graph))
            if fmt == "svg":
                atomic_write_text(out, treelayout.to_svg(lay))
            else:
                treelayout.write_png(lay, out)
        else:
            graph.write(out, format=fmt)
    except (OSError, AssertionError) as exc:  # pydot raises AssertionError for dot failures
        print(f"{out}: rendering failed: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"wrote {out}")
    return EXIT_OK


def cmd_replay(args: argparse.Namespace) -> int:
    """``bt-assembly replay RUN.jsonl``: prints the tick log tick by tick; 2 for a file that is not
    a tick log."""
    from bt_assembly.skills.ticklog import replay

    try:
        n = replay(args.log, out=sys.stdout, delay=args.delay)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    del n
    return EXIT_OK


def add_tree_subcommands(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Registers ``validate``, ``render`` and ``replay`` (each sets ``func``)."""
    p = subparsers.add_parser("validate", help="check any of the project's YAML files",
                              description="Check YAML files of every kind the project reads "
                                          "(tree, scenario, suite, gains, training config, "
                                          "policy manifest); exit 0 if all are valid, 2 if "
                                          "any is not.")
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="tree, scenario, suite, gains, training config or policy manifest")
    p.set_defaults(func=cmd_validate)

    p = subparsers.add_parser("render", help="draw a tree (.dot/.svg/.png or text)",
                              description="Draw a tree file as a graph or as text. A file "
                              "with skills but no root: draws the skills it defines, as one "
                              "diagram (several: each a subtree of one root).")
    p.add_argument("tree", metavar="TREE", help="tree YAML (or a skill library)")
    p.add_argument("-o", "--output", metavar="OUT",
                   help="output file: .dot, .svg or .png (no Graphviz needed)")
    p.add_argument("--ascii", action="store_true",
                   help="print the tree as text (the default without -o)")
    p.add_argument("--collapse-decorators", action="store_true",
                   help="draw decorators without their children")
    p.add_argument("--qualified-names", action="store_true",
                   help="add each node's Python class to its label")
    p.add_argument("--engine", choices=("auto", "graphviz", "python"), default="auto",
                   help="layout for .svg/.png: Graphviz's dot, the built-in pure-Python tree "
                        "layout, or auto (default): dot when installed, else python")
    p.set_defaults(func=cmd_render)

    p = subparsers.add_parser("replay", help="print a tick log as trees, tick by tick",
                              description="Print a tick log (run --log) as trees with "
                                          "statuses, feedback and values.")
    p.add_argument("log", metavar="RUN.jsonl", help="tick log")
    p.add_argument("--delay", type=float_range(0.0, 3600.0), default=0.0, metavar="S",
                   help="seconds to wait between ticks (default 0)")
    p.set_defaults(func=cmd_replay)
