"""``rocsafe-dbn study``: a parameter study (a sweep of configurations) run locally or on Dask."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from rocsafe_dbn import _json as strict_json
from rocsafe_dbn.cli._help import HelpFormatter, examples
from rocsafe_dbn.cli._limits import add_limit_options, limits_from_args

if TYPE_CHECKING:
    from rocsafe_dbn.study import StudyResult


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "study",
        formatter_class=HelpFormatter,
        epilog=examples(
            'rocsafe-dbn study experiments/studies/example.toml --workers 2',
            'rocsafe-dbn study experiments/studies/example.toml --scheduler tcp://HOST:8786   # on Dask',
        ),
        help="run a parameter study (the Cartesian product of a [sweep]) locally or on Dask",
        description="Run every point of a study file: a simulate configuration plus a [sweep] "
                    "table of dotted paths and lists, e.g. \"model.p_present\" = [0.25, 0.5]. "
                    "Serial by default; --workers N starts N local worker processes; --scheduler "
                    "connects to a running Dask scheduler. Results are the same in every case, "
                    "and a rerun resumes from the store.",
    )
    parser.add_argument("study", help="study file (TOML)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=1, metavar="N",
                       help="local worker processes (default 1: this process)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="address of a running Dask scheduler, e.g. tcp://host:8786")
    parser.add_argument("--out", metavar="DIR",
                        help="result store (default: results/studies/<study file name>; "
                             "rerunning resumes)")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--connect-timeout", type=float, default=30.0, metavar="S",
                        help="seconds to wait for the --scheduler to answer (default 30)")
    add_limit_options(parser, points=True)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rocsafe_dbn.spec import Study
    from rocsafe_dbn.study import run_study

    # Options first: a bad one is reported before any file is read or written.
    limits = limits_from_args(args)
    if args.workers < 1:
        raise ValueError(f"--workers must be a positive integer, got {args.workers}")
    if not 0 < args.connect_timeout < float("inf"):
        raise ValueError(f"--connect-timeout must be a positive number of seconds, got "
                         f"{args.connect_timeout}")
    study = Study.load(args.study, max_points=limits.max_points, progress=not args.json)
    out = Path(args.out) if args.out else Path("results") / "studies" / Path(args.study).stem
    result = run_study(study, out=out, workers=args.workers, scheduler=args.scheduler,
                       progress=not args.json, limits=limits,
                       connect_timeout=args.connect_timeout)
    if args.json:
        print(strict_json.dumps(result.to_json(), indent=2))
        return 0
    print(text_table(result))
    if result.loaded_blocks:
        print(f"\n(resumed: {result.loaded_blocks} block(s) loaded from {out})", file=sys.stderr)
    print(f"\nresults: {out}")
    return 0


def text_table(result: StudyResult) -> str:
    """One row per point and strategy: the swept values, then the main summary columns."""
    keys = result.study.keys
    width = {k: max(len(k), *(len(repr(p.point.values[k])) for p in result.points)) for k in keys}
    header = "".join(f"{k:<{width[k] + 2}}" for k in keys)
    header += f"{'strategy':<16}{'runs':>6}{'mean TTD':>10}{'SD TTD':>9}{'FN rate':>9}{'wrong loc':>10}"
    units = " " * (sum(width[k] + 2 for k in keys) + 22) + f"{'(steps)':>10}{'(steps)':>9}"
    lines = [header, units, "-" * len(header)]
    for p in result.points:
        for s in p.experiment.summaries:
            lines.append("".join(f"{p.point.values[k]!r:<{width[k] + 2}}" for k in keys)
                         + f"{s.strategy:<16}{s.runs:>6}{s.mean_ttd:>10.2f}{s.sd_ttd:>9.2f}"
                         f"{s.false_negative_rate:>9.3f}{s.wrong_location_rate:>10.3f}")
    lines.append("TTD: time to decision, in steps (each drone takes one reading a step); FN rate and "
                 "wrong loc: fractions of runs")
    return "\n".join(lines)
