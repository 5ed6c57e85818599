"""Entry point of the ``rocsafe-dbn`` command.

Every subcommand lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (a callable taking
the parsed namespace and returning an exit code). Modules are imported lazily so that
``rocsafe-dbn --help`` does not pay for pgmpy, OR-Tools or Dask.
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import os
import sys
import threading
from typing import NoReturn

from rocsafe_dbn.cli._help import HelpFormatter, examples

# Subcommand modules, in the order ``--help`` lists them.
SUBCOMMAND_MODULES = [
    "rocsafe_dbn.cli.simulate",
    "rocsafe_dbn.cli.study",
    "rocsafe_dbn.cli.experiments",
    "rocsafe_dbn.cli.grid",
    "rocsafe_dbn.cli.plan",
    "rocsafe_dbn.cli.replan",
    "rocsafe_dbn.cli.live",
    "rocsafe_dbn.cli.serve",
    "rocsafe_dbn.cli.fit",
    "rocsafe_dbn.cli.schema",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rocsafe-dbn",
        description="DBN-based search planning for drone teams in hazardous scenes.",
        formatter_class=HelpFormatter,
        epilog=examples("rocsafe-dbn simulate --runs 200 --no-plots   # a first experiment",
                        "rocsafe-dbn COMMAND --help                   # each command's options"),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in SUBCOMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


def _version() -> str:
    """The installed distribution's version (its metadata, so never out of step with the build)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rocsafe-dbn")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def main(argv: list[str] | None = None) -> int:
    try:
        return _run(argv)
    except BrokenPipeError:
        # The reader went away (``| head``): stop quietly. Python would flush stdout
        # again at exit and report the same error, so point it at /dev/null first.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, what a shell reports for a killed writer


def console() -> NoReturn:
    """The installed ``rocsafe-dbn`` command: :func:`main`, then a quick exit.

    Python's exit frees every object of the interpreter one by one: after a search that is
    numba's and LLVM's many thousands, about 0.2 CPU seconds of a warm ``simulate`` (as long
    as 10,000 searches on the kernel). The command has finished by then, so it does what that
    exit does that anyone can see (waits for running threads, runs the exit handlers, flushes
    the standard streams) and leaves without the teardown. :func:`main` itself returns, for
    callers in Python.
    """
    code = main()
    if any(thread.is_alive() and not thread.daemon for thread in threading.enumerate()
           if thread is not threading.main_thread()):
        sys.exit(code)  # Python's exit waits for them
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # the reader went away, or the stream is closed
            pass
    os._exit(code)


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
    except BrokenPipeError:
        raise  # main's handler: the reader went away, not an error of the user's
    except KeyboardInterrupt:
        # Finished blocks are in the store (each written whole), so the same command resumes.
        print(f"\nrocsafe-dbn {args.command}: interrupted; finished results are kept: run the "
              f"same command again to resume", file=sys.stderr)
        return 130  # 128 + SIGINT, what a shell reports for an interrupted command
    except Exception as error:  # the one error boundary of every command
        message = user_error_message(error, args)
        if message is None:
            raise  # a bug, not a user error: the traceback is what a report needs
        print(f"rocsafe-dbn {args.command}: error: {message}", file=sys.stderr)
        return 2


def user_error_message(error: BaseException, args: argparse.Namespace) -> str | None:
    """One line naming what went wrong and what to do, or ``None`` for an unexpected error.

    Parameters
    ----------
    error
        The exception a command raised.
    args
        The command's parsed arguments (to name its input files where the error does not).

    Returns
    -------
    str or None
        The message (without the ``rocsafe-dbn CMD: error:`` prefix), or ``None`` when the
        exception is a bug of the program rather than a problem with the input or the machine.
    """
    if isinstance(error, UnicodeDecodeError):
        # Checked before ValueError (its base): the codec's message names no file.
        files = _input_files(args)
        where = " or ".join(files) if files else "an input file"
        byte = error.object[error.start] if error.start < len(error.object) else 0
        return (f"{where} is not UTF-8 text (byte 0x{byte:02x} at position {error.start}); "
                f"give a TOML, GeoJSON or JSON text file")
    if isinstance(error, ImportError):
        from rocsafe_dbn._extras import missing_extra_message

        return missing_extra_message(error)
    if isinstance(error, RecursionError):
        files = _input_files(args)
        where = " or ".join(files) if files else "an input"
        return f"{where} is nested too deeply to read (thousands of levels); check the file"
    if isinstance(error, ValueError):
        return str(error)
    if isinstance(error, OverflowError):
        return f"a number is too large ({error}); check the input's values"
    if isinstance(error, MemoryError):
        return ("out of memory; use fewer runs per block ([run] block_size), fewer runs or a "
                "smaller grid, or close other programs")
    if isinstance(error, TimeoutError) or _is_unreachable_scheduler(error):
        return (f"cannot reach the Dask scheduler ({error}); start one (`dask scheduler`) and "
                f"give its address, or drop --scheduler to run locally")
    if isinstance(error, OSError):
        return _os_error_message(error)
    return None


def _os_error_message(error: OSError) -> str:
    """``<file>: <reason>`` with a hint for the common cases."""
    reason = error.strerror or str(error)
    name = error.filename
    hint = ""
    if isinstance(error, IsADirectoryError):
        hint = " (a directory where a file is expected: give a file name)"
    elif isinstance(error, NotADirectoryError):
        hint = " (a file where a directory is expected: give a directory, or remove the file)"
    elif isinstance(error, PermissionError):
        hint = " (check its permissions)"
    elif error.errno == 28:  # ENOSPC
        hint = " (free some disk space, or write elsewhere)"
    if name is None:
        return f"{reason}{hint}"
    target = f" -> {error.filename2}" if error.filename2 else ""
    return f"{name}{target}: {reason}{hint}"


def _is_unreachable_scheduler(error: BaseException) -> bool:
    # distributed raises a bare OSError ("Timed out trying to connect to tcp://...") or
    # its own CommClosedError; both mean nothing answered at the address.
    text = str(error)
    return isinstance(error, OSError) and error.filename is None and (
        "trying to connect" in text or type(error).__name__ == "CommClosedError")


def _input_files(args: argparse.Namespace) -> list[str]:
    """The existing files named by a command's arguments (for errors that name none)."""
    found = []
    for value in vars(args).values():
        for item in value if isinstance(value, list) else [value]:
            if isinstance(item, str) and os.path.isfile(item):
                found.append(item)
    return found


if __name__ == "__main__":
    console()
