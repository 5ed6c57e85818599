"""Entry point of the ``rocsafe-dbn`` command.

Every subcommand lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (a callable taking
the parsed namespace and returning an exit code). Modules are imported lazily so that
``rocsafe-dbn --help`` does not pay for pgmpy, OR-Tools or Dask.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Subcommand modules, in the order ``--help`` lists them.
SUBCOMMAND_MODULES = [
    "rocsafe_dbn.cli.simulate",
    "rocsafe_dbn.cli.study",
    "rocsafe_dbn.cli.experiments",
    "rocsafe_dbn.cli.grid",
    "rocsafe_dbn.cli.plan",
    "rocsafe_dbn.cli.serve",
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
    try:
        return _run(argv)
    except BrokenPipeError:
        # The reader went away (``| head``): stop quietly. Python would flush stdout
        # again at exit and report the same error, so point it at /dev/null first.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, what a shell reports for a killed writer


def _run(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside main's handler
        return code
    except (ValueError, FileNotFoundError) as error:
        # Bad input from the user: one clear line, no traceback.
        print(f"rocsafe-dbn {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
