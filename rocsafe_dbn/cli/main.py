"""Entry point of the ``rocsafe-dbn`` command.

Every subcommand lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (a callable taking
the parsed namespace and returning an exit code). Modules are imported lazily so that
``rocsafe-dbn --help`` does not pay for pgmpy, OR-Tools or Dask.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Subcommand modules, in the order ``--help`` lists them.
SUBCOMMAND_MODULES = [
    "rocsafe_dbn.cli.simulate",
    "rocsafe_dbn.cli.study",
    "rocsafe_dbn.cli.experiments",
    "rocsafe_dbn.cli.grid",
    "rocsafe_dbn.cli.plan",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rocsafe-dbn",
        description="DBN-based search planning for drone teams in hazardous scenes.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in SUBCOMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as error:
        # Bad input from the user: one clear line, no traceback.
        print(f"rocsafe-dbn {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
