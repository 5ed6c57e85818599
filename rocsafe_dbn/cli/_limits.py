"""The ``--max-cells``, ``--max-memory`` and ``--max-points`` options shared by the commands that
run simulations (see :mod:`rocsafe_dbn.simulation.limits`)."""

from __future__ import annotations

import argparse

# The defaults of simulation.limits.Limits, repeated so that ``--help`` imports nothing heavy
# (a test checks that they agree).
DEFAULT_MAX_CELLS = 1_000_000
DEFAULT_MAX_MEMORY_GIB = 8.0
DEFAULT_MAX_POINTS = 10_000


def add_limit_options(parser: argparse.ArgumentParser, points: bool = False) -> None:
    """Add the size-limit options to ``parser`` (``--max-points`` only with ``points``)."""
    group = parser.add_argument_group("size limits (checked before anything is allocated)")
    group.add_argument("--max-cells", type=int, default=DEFAULT_MAX_CELLS, metavar="N",
                       help=f"refuse grids of more cells (default {DEFAULT_MAX_CELLS})")
    group.add_argument("--max-memory", type=float, default=DEFAULT_MAX_MEMORY_GIB, metavar="GIB",
                       help=f"refuse experiments estimated to need more memory, in GiB "
                            f"(default {DEFAULT_MAX_MEMORY_GIB:g})")
    if points:
        group.add_argument("--max-points", type=int, default=DEFAULT_MAX_POINTS, metavar="N",
                           help=f"refuse studies of more sweep points (default {DEFAULT_MAX_POINTS})")


def limits_from_args(args: argparse.Namespace):  # -> Limits (imported lazily)
    """The :class:`~rocsafe_dbn.simulation.limits.Limits` the options give; a bad value is a
    ``ValueError`` naming the option."""
    from rocsafe_dbn.simulation.limits import Limits

    if args.max_cells < 1:
        raise ValueError(f"--max-cells must be a positive integer, got {args.max_cells}")
    if not (0 < args.max_memory < float("inf")):
        raise ValueError(f"--max-memory must be a positive number of GiB, got {args.max_memory}")
    max_points = getattr(args, "max_points", DEFAULT_MAX_POINTS)
    if max_points < 1:
        raise ValueError(f"--max-points must be a positive integer, got {max_points}")
    return Limits(max_cells=args.max_cells, max_memory_gib=args.max_memory, max_points=max_points)
