"""``rocsafe-dbn simulate``: Monte Carlo search experiments from a TOML configuration."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rocsafe_dbn import _json as strict_json
from rocsafe_dbn.cli._help import HelpFormatter, examples
from rocsafe_dbn.cli._limits import add_limit_options, limits_from_args
from rocsafe_dbn.strategies import StrategyName

# The default experiment compares the source's strategies and cost_weighted (as before
# information_rate was added; name it with --strategy).
DEFAULT_STRATEGIES = [s.value for s in StrategyName if s is not StrategyName.INFORMATION_RATE]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "simulate",
        formatter_class=HelpFormatter,
        epilog=examples(
            'rocsafe-dbn simulate --runs 200 --no-plots       # the default experiment, fewer runs',
            'rocsafe-dbn simulate experiments/variants/moving_target_known.toml --runs 300 --json',
        ),
        help="run Monte Carlo searches and report time to decision and error rates",
        description="Run N simulated searches per strategy. Without CONFIG, the built-in default "
                    "experiment (10 x 10 grid, fpr 0.2, fnr 0.15, 5000 runs) "
                    "for every strategy.",
    )
    parser.add_argument("config", nargs="?", help="TOML configuration file")
    parser.add_argument("--runs", type=int, help="runs per strategy (overrides [run] runs)")
    parser.add_argument("--seed", type=int, help="random seed (overrides [run] seed)")
    parser.add_argument("--strategy", action="append", metavar="NAME",
                        help=f"strategy to run (repeatable): {', '.join(s.value for s in StrategyName)}")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--out", metavar="DIR", default="results",
                        help="result store and figures (default: ./results; rerunning resumes)")
    parser.add_argument("--no-store", action="store_true", help="keep nothing on disk")
    parser.add_argument("--workers", type=int, default=1, help="local worker processes")
    parser.add_argument("--no-plots", action="store_true", help="do not write PNG figures")
    parser.add_argument("--log-readings", metavar="LOG.csv",
                        help="also write the readings of --log-runs searches of the first strategy "
                             "(the one-run reference loop, seeded by [run] seed) as a logged-search "
                             "CSV (run, step, cell, reading), the input of `rocsafe-dbn fit`")
    parser.add_argument("--log-runs", type=int, default=100, metavar="N",
                        help="searches written by --log-readings (default 100)")
    add_limit_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rocsafe_dbn.simulation import build_scenario, run_experiment
    from rocsafe_dbn.simulation.limits import check_size
    from rocsafe_dbn.simulation.report import text_table, write_figures
    from rocsafe_dbn.spec import ExperimentSpec

    # Options first: a bad one is reported before any file is read or written.
    limits = limits_from_args(args)
    if args.workers < 1:
        raise ValueError(f"--workers must be a positive integer, got {args.workers}")
    if args.runs is not None and args.runs < 1:
        raise ValueError(f"--runs must be a positive integer, got {args.runs}")
    if args.seed is not None and args.seed < 0:
        raise ValueError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.log_runs < 1:
        raise ValueError(f"--log-runs must be a positive integer, got {args.log_runs}")
    if args.log_readings is not None:
        log_path = Path(args.log_readings)
        if log_path.is_dir() or not log_path.parent.is_dir():
            raise ValueError(f"--log-readings {args.log_readings}: give a file in an existing folder")
    if args.config:
        config = ExperimentSpec.load(args.config)
    else:
        config = ExperimentSpec().with_strategies(DEFAULT_STRATEGIES)
    if args.strategy:
        config = config.with_strategies(args.strategy)
    changes = {}
    if args.runs is not None:
        changes["runs"] = args.runs
    if args.seed is not None:
        changes["seed"] = args.seed
    if changes:
        config = config.replace_run(**changes)
    # Sized, then built (every cross-field check), before anything is written or shown.
    check_size(config, limits, args.workers)
    scenario = build_scenario(config)
    if args.log_readings is not None and scenario.n_agents != 1:
        raise ValueError("--log-readings logs one-agent searches; the configuration has "
                         f"{scenario.n_agents} agents")
    out = None if args.no_store else Path(args.out)
    result = run_experiment(scenario, out=out, workers=args.workers, progress=not args.json,
                            limits=limits)
    figures = []
    if out is not None and not args.no_plots:
        figures = write_figures(result, out / scenario.fingerprint / "figures")
    if args.json:
        if args.log_readings is not None:
            write_reading_log(scenario, Path(args.log_readings), args.log_runs)
        # Which implementation simulated each strategy (docs/performance.md).
        print(strict_json.dumps({"results": [s.to_json() for s in result.summaries],
                                 "loops": result.loop_names()}, indent=2))
        return 0
    if args.log_readings is not None:
        write_reading_log(scenario, Path(args.log_readings), args.log_runs)
    print(text_table(result))
    if result.loaded_blocks:
        print(f"\n(resumed: {result.loaded_blocks} block(s) loaded from {out})", file=sys.stderr)
    if figures:
        print(f"\nfigures: {figures[0].parent}")
    return 0


def write_reading_log(scenario, path: Path, runs: int) -> None:
    """``runs`` searches of the scenario's first strategy by the one-run reference loop
    (worlds sampled from the declared world model, starts uniform), written as a logged search."""
    import numpy as np

    from rocsafe_dbn.learning.data import write_search_log
    from rocsafe_dbn.simulation.agent import Agent, World, search_once

    if scenario.n_agents != 1:
        raise ValueError("--log-readings logs one-agent searches; the configuration has "
                         f"{scenario.n_agents} agents")
    world = World.from_scenario(scenario)
    agent = Agent.from_scenario(scenario, scenario.teams[0].strategies[0])
    rng = np.random.default_rng(np.random.SeedSequence(scenario.run.seed, spawn_key=(7, 7)))
    rows = []
    for run in range(runs):
        result = search_once(world, agent, int(rng.integers(world.grid.n_cells)), rng,
                             max_steps=scenario.run.max_steps)
        rows += [(run, step + 1, int(cell), int(value))
                 for step, (cell, value) in enumerate(zip(result.cells, result.readings))]
    write_search_log(path, rows)
