"""Size checks made before anything is allocated or written: grid cells, memory, study points.

An experiment's memory is estimated from its configuration alone (nothing is built), or from
its built :class:`~rocsafe_dbn.simulation.scenario_types.Scenario` (the same figures):

- each worker process holds one block of beliefs, ``block_size x agents x (cells + 1)``
  float64 values, with room for the update's temporaries (x 4), and, for the strategies that
  rank cells by distance (``saccadic``, ``epsilon_greedy``, ``cost_weighted``), the
  ``cells x cells`` tables of distances and tie ranks (about 24 bytes per pair);
- the parent process holds every run's records (about ``8 x (6 + 2 targets + 3 agents
  + agents x max_targets)`` bytes per run and strategy), twice while the blocks are joined.

The estimate is for the grid fast path; a declared model with more hidden variables needs more,
and whatever the estimate misses still ends as a one-line "out of memory" error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rocsafe_dbn.simulation.config import ExperimentConfig
from rocsafe_dbn.simulation.scenario_types import Scenario
from rocsafe_dbn.strategies import StrategyName

__all__ = ["DEFAULT_LIMITS", "Limits", "SizeLimitError", "check_size", "estimated_memory"]

GIB = 1024**3

# Strategies that precompute (cells, cells) tables of distances and tie ranks.
PAIRWISE_STRATEGIES = frozenset({StrategyName.SACCADIC, StrategyName.EPSILON_GREEDY,
                                 StrategyName.COST_WEIGHTED})
PAIR_BYTES = 24  # float64 distances + int32 ranks + bool masks + one float64 temporary
BELIEF_TEMPORARIES = 4  # the belief and the update's temporaries, as float64 copies


class SizeLimitError(ValueError):
    """A configuration larger than a limit; the message names the limit and its option."""


@dataclass(frozen=True)
class Limits:
    """Upper bounds on what one command may take on.

    Attributes
    ----------
    max_cells
        Grid cells (``rows x cols``, or the number of ``cells``). Option ``--max-cells``.
    max_memory_gib
        Estimated memory of an experiment, in GiB (see the module docstring). Option
        ``--max-memory``.
    max_points
        Points of a study (the product of the ``[sweep]`` list lengths). Option ``--max-points``.
    """

    max_cells: int = 1_000_000
    max_memory_gib: float = 8.0
    max_points: int = 10_000

    def __post_init__(self) -> None:
        for name in ("max_cells", "max_points"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not (isinstance(self.max_memory_gib, (int, float)) and math.isfinite(self.max_memory_gib)
                and self.max_memory_gib > 0):
            raise ValueError(f"max_memory_gib must be a positive number of GiB, got "
                             f"{self.max_memory_gib!r}")


DEFAULT_LIMITS = Limits()


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes an experiment needs: ``block`` per worker process, ``records`` in the parent."""

    block: int
    pairwise: int
    records: int
    workers: int

    @property
    def total(self) -> int:
        return self.workers * (self.block + self.pairwise) + self.records


@dataclass(frozen=True)
class _Figures:
    """What the estimate reads of an experiment: the same from a configuration and a scenario."""

    cells: int
    shape: str  # how the grid's size was given, for the message
    agents: int
    strategies: frozenset[StrategyName]
    teams: int
    block_size: int
    runs: int
    target_limit: int
    targets: int


def _figures(experiment: ExperimentConfig | Scenario) -> _Figures:
    if isinstance(experiment, Scenario):
        n = experiment.grid.n_cells
        return _Figures(n, f"the grid's {n} cells", experiment.n_agents,
                        frozenset(s for t in experiment.teams for s in t.strategies),
                        len(experiment.teams), experiment.run.block_size, experiment.run.runs,
                        experiment.target_limit, experiment.targets)
    config = experiment
    strategies = ({a.strategy or config.search.strategy[0] for a in config.agent} if config.agent
                  else set(config.search.strategy))
    shape = ("grid.cells" if config.grid.cells is not None
             else f"grid.rows x grid.cols = {config.grid.rows} x {config.grid.cols}")
    return _Figures(n_cells(config), shape, config.n_agents, frozenset(strategies),
                    1 if config.agent else len(config.search.strategy), config.run.block_size,
                    config.run.runs, config.search.target_limit, config.search.targets)


def n_cells(config: ExperimentConfig) -> int:
    """Cells of the configured grid (``rows x cols``, or the explicit ``cells``)."""
    if config.grid.cells is not None:
        return len(config.grid.cells)
    return config.grid.rows * config.grid.cols


def estimated_memory(experiment: ExperimentConfig | Scenario, workers: int = 1) -> MemoryEstimate:
    """The memory an experiment (its configuration or its scenario) needs run on ``workers``
    processes (see the module docstring)."""
    f = _figures(experiment)
    n, agents = f.cells, f.agents
    block_runs = min(f.block_size, f.runs)
    block = block_runs * agents * (n + 1) * 8 * BELIEF_TEMPORARIES
    pairwise = n * n * PAIR_BYTES if f.strategies & PAIRWISE_STRATEGIES else 0
    k, t = f.target_limit, f.targets
    per_run = 8 * (6 + 2 * t + 3 * agents + agents * k) + k
    records = 2 * f.runs * f.teams * per_run
    return MemoryEstimate(block=block, pairwise=pairwise, records=records,
                          workers=max(1, min(workers, f.teams * -(-f.runs // f.block_size))))


def check_size(experiment: ExperimentConfig | Scenario, limits: Limits = DEFAULT_LIMITS, workers: int = 1,
               where: str = "") -> MemoryEstimate:
    """Refuse an experiment larger than ``limits``; nothing is allocated to find out.

    Parameters
    ----------
    experiment
        A validated configuration (checked before anything is built), or a built
        :class:`~rocsafe_dbn.simulation.scenario_types.Scenario`.
    limits
        The bounds (see :class:`Limits`).
    workers
        Local worker processes it will run on (each holds a block).
    where
        Prefix of the error message (a study names its point).

    Returns
    -------
    MemoryEstimate
        The estimate that passed.

    Raises
    ------
    SizeLimitError
        Naming the size, the limit and the option that raises it.
    """
    prefix = f"{where}: " if where else ""
    f = _figures(experiment)
    n = f.cells
    if n > limits.max_cells:
        raise SizeLimitError(f"{prefix}{f.shape} = {n} cells is above the limit of "
                             f"{limits.max_cells} cells; use a coarser grid, or raise the limit "
                             f"with --max-cells N")
    estimate = estimated_memory(experiment, workers)
    if estimate.total > limits.max_memory_gib * GIB:
        parts = [f"blocks of {min(f.block_size, f.runs)} runs x "
                 f"{f.agents} agent(s) x {n + 1} belief states: "
                 f"{_gib(estimate.block)} per worker"]
        if estimate.pairwise:
            parts.append(f"{n} x {n} distance tables: {_gib(estimate.pairwise)} per worker")
        parts.append(f"records of {f.runs} runs per strategy: {_gib(estimate.records)}")
        raise SizeLimitError(
            f"{prefix}this experiment needs about {_gib(estimate.total)} of memory "
            f"({'; '.join(parts)}), above the limit of {limits.max_memory_gib:g} GiB; lower "
            f"[run] block_size, [run] runs or the grid, or raise the limit with --max-memory GIB")
    return estimate


def _gib(n_bytes: int) -> str:
    value = n_bytes / GIB
    if value < 0.1:
        return f"{n_bytes / 1024**2:.3g} MiB"
    return f"{value:.3g} GiB" if value < 1e6 else f"{value:.3e} GiB"
