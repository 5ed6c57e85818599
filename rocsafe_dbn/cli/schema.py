"""``rocsafe-dbn schema``: the JSON Schema of a kind of input file."""

from __future__ import annotations

import argparse
import json
import sys

from rocsafe_dbn.cli._help import HelpFormatter, examples

KINDS = ("simulate", "study", "drones")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "schema",
        help="print the JSON Schema of a simulate configuration, a study file or a drone file",
        description="Print the JSON Schema (draft 2020-12) of an input file: every section and "
                    "key, its type, allowed values, range and default. Editors with a TOML "
                    "language server (Taplo, VS Code's Even Better TOML) validate and complete "
                    "files from it. Contradictions between keys are checked when a file is read.",
        formatter_class=HelpFormatter,
        epilog=examples("rocsafe-dbn schema simulate",
                        "rocsafe-dbn schema drones"),
    )
    parser.add_argument("kind", choices=KINDS,
                        help="simulate (a configuration file), study (a study file), drones (a "
                             "drone file for plan --drone-config)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rocsafe_dbn.spec import json_schema

    json.dump(json_schema(args.kind), sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")
    return 0
