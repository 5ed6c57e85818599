"""``rocsafe-dbn experiments``: reproduce the source's search studies from ``experiments/``."""

from __future__ import annotations

import argparse
from pathlib import Path

from rocsafe_dbn.cli._help import HelpFormatter, examples
from rocsafe_dbn.cli._limits import add_limit_options, limits_from_args


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "experiments",
        formatter_class=HelpFormatter,
        epilog=examples(
            'rocsafe-dbn experiments experiments/search/single_target --runs 200 --out results/experiments',
        ),
        help="run every experiment configuration under a directory; write tables and figures",
        description="Run each TOML configuration found under PATH (default: experiments/search) "
                    "and write per-experiment Markdown/CSV tables, PNG figures and a combined "
                    "summary into --out.",
    )
    parser.add_argument("paths", nargs="*", default=["experiments/search"], metavar="PATH")
    parser.add_argument("--out", default="results/experiments", metavar="DIR")
    parser.add_argument("--runs", type=int, help="override [run] runs of every configuration")
    parser.add_argument("--workers", type=int, default=1, help="local worker processes")
    add_limit_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rocsafe_dbn.simulation.experiments import reproduce

    limits = limits_from_args(args)
    if args.workers < 1:
        raise ValueError(f"--workers must be a positive integer, got {args.workers}")
    if args.runs is not None and args.runs < 1:
        raise ValueError(f"--runs must be a positive integer, got {args.runs}")
    out = Path(args.out)
    done = reproduce([Path(p) for p in args.paths], out, runs=args.runs, workers=args.workers,
                     limits=limits)
    print(f"\n{len(done)} experiment(s); summary: {out / 'summary.md'}")
    return 0
