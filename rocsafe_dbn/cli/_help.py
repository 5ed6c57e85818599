"""Help texts of the ``rocsafe-dbn`` subcommands: the description wrapped to the terminal, the
examples at the end kept line for line (argparse would rewrap them into one paragraph)."""

from __future__ import annotations

import argparse

EXAMPLES_HEADING = "examples:"


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter, except that an epilog starting with ``examples:`` is printed as
    written (one command a line), as :class:`argparse.RawDescriptionHelpFormatter` would."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text.startswith(EXAMPLES_HEADING):
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def examples(*lines: str) -> str:
    """The epilog of a subcommand's ``--help``: ``lines`` (commands, each optionally followed
    by ``  # comment``) under an ``examples:`` heading."""
    return EXAMPLES_HEADING + "\n" + "\n".join(f"  {line}" for line in lines)
