"""``bt-assembly schema``: writes the JSON Schema files of the YAML kinds and, with
``--readme FILE``, regenerates the marked reference tables of a Markdown page
(``docs/reference.md``) (:mod:`bt_assembly.schemas`,
:mod:`bt_assembly.schema_docs`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from bt_assembly.errors import ConfigError
from bt_assembly.reader import MiB, check_writable, read_text

EXIT_OK = 0


def cmd_schema(args: argparse.Namespace) -> int:
    """Writes the schema files into ``--out`` (and regenerates ``--readme``'s tables), printing
    each path; exit 0, or a one-line :class:`ConfigError` (exit 2) before anything is written
    when an output cannot be written or the README lacks a block."""
    from bt_assembly.atomic import atomic_write_text
    from bt_assembly.schema_docs import update_readme
    from bt_assembly.schemas import write_schemas

    check_writable(args.out, "--out", folder=True)
    text = new = ""
    if args.readme:
        check_writable(args.readme, "--readme")
        text = read_text(args.readme, "README", limit=4 * MiB)
        new = update_readme(text, args.readme)  # refuses a README without the blocks first
    try:
        paths = write_schemas(args.out)
    except OSError as exc:
        raise ConfigError(f"cannot write the schemas: {exc.strerror or exc}", file=args.out,
                          field="--out") from None
    for path in paths:
        print(f"wrote {path}")
    if args.readme:
        if new != text:
            atomic_write_text(Path(args.readme), new)
            print(f"updated {args.readme}")
        else:
            print(f"{args.readme} is up to date")
    return EXIT_OK


def add_subcommands(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Registers ``schema`` (sets ``func``)."""
    p = subparsers.add_parser("schema", help="write the JSON Schema files of the YAML kinds",
                              description="Write one JSON Schema file per YAML kind (tree, "
                                          "scenario, suite, gains, training config, policy "
                                          "manifest), generated from the declarations the "
                                          "loaders validate with; editors read them through "
                                          "a '# yaml-language-server: $schema=...' line.")
    p.add_argument("--out", default="schemas", metavar="DIR",
                   help="folder to write the *.schema.json files into (default: schemas)")
    p.add_argument("--readme", metavar="FILE",
                   help="also regenerate the marked reference tables in this Markdown page "
                        "(docs/reference.md)")
    p.set_defaults(func=cmd_schema)
