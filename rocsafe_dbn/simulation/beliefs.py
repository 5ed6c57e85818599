"""The agents' beliefs in the engine: the batched filter protocol over a team's rows.

Row ``r * A + a`` is agent ``a`` of run ``r``. Each class implements
:class:`~rocsafe_dbn.inference.protocol.BatchFilter` over those ``R * A`` rows, plus
:meth:`observe` (each agent moves and reads: one slice of its own model):
:class:`StaticTargetBeliefs` keeps them as rows of one
:class:`~rocsafe_dbn.inference.BatchStaticTargetFilter` (a static single target, known positions: O(1)
per reading); :class:`ExactBeliefs` as one :class:`~rocsafe_dbn.inference.BatchExactFilter` per
agent (any declared search model); :class:`ParticleBeliefs` as one
:class:`~rocsafe_dbn.inference.BatchParticleFilter` per agent (models too large for the exact
joint). All read the sensor's rates from the agents' model CPDs (:attr:`fpr`, :attr:`fnr`, one
per agent: what :meth:`update` takes for a reading shared by agent ``k``).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rocsafe_dbn.inference import (
    BatchExactFilter,
    BatchParticleFilter,
    BatchStaticTargetFilter,
    FilterKind,
)
from rocsafe_dbn.models.cpds import BinarySensorCPD
from rocsafe_dbn.models.network import TwoTBN


def _deprecated(old: str, new: str) -> None:
    warnings.warn(f"{old} is deprecated; use {new} (the batched filter protocol)",
                  DeprecationWarning, stacklevel=3)


class _TeamRows:
    """The deprecated spellings of the team beliefs, shared by the three classes."""

    fpr: np.ndarray
    fnr: np.ndarray

    def strategy_belief(self, rows: np.ndarray) -> np.ndarray:
        """Deprecated: :meth:`predicted_belief`."""
        _deprecated("strategy_belief(rows)", "predicted_belief(rows)")
        team: Any = self  # every subclass implements the protocol
        return np.asarray(team.predicted_belief(rows))

    def most_probable(self, rows: np.ndarray) -> np.ndarray:
        """Deprecated: :meth:`most_probable_cells`."""
        _deprecated("most_probable(rows)", "most_probable_cells(rows)")
        team: Any = self
        return np.asarray(team.most_probable_cells(rows))

    def share(self, rows: np.ndarray, readers: np.ndarray, cells: np.ndarray,
              values: np.ndarray) -> None:
        """Deprecated: :meth:`update` with the readers' rates."""
        _deprecated("share(rows, readers, cells, values)", "update(rows, cells, values, fpr, fnr)")
        team: Any = self
        team.update(rows, cells, values, self.fpr[readers], self.fnr[readers])


class StaticTargetBeliefs(_TeamRows):
    """Every agent's belief as a row of one :class:`BatchStaticTargetFilter`."""

    kind = FilterKind.STATIC_TARGET

    def __init__(self, prior: np.ndarray, sensors: tuple[BinarySensorCPD | None, ...]) -> None:
        if any(s is None for s in sensors):
            raise ValueError("the static-target fast path needs each agent's binary sensor CPD")
        self.filt = BatchStaticTargetFilter(prior)
        self.runs = self.filt.runs
        self.n = prior.shape[1] - 1
        self.fpr = np.array([s.fpr for s in sensors if s is not None])
        self.fnr = np.array([s.fnr for s in sensors if s is not None])
        self.prior_log_odds = self.filt.prior_log_odds.copy()

    @property
    def log_evidence(self) -> np.ndarray:
        return self.filt.log_evidence

    def predicted_belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        return self.filt.belief(rows)

    def belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        return self.filt.belief(rows)

    def p_present(self, rows: ArrayLike | None = None) -> np.ndarray:
        return self.filt.p_present(rows)

    def known(self, rows: ArrayLike | None = None) -> dict[str, np.ndarray]:
        return {}

    def observe(self, rows: np.ndarray, agents: np.ndarray, cells: np.ndarray, values: np.ndarray,
                evidence: Mapping[str, np.ndarray] | None = None) -> None:
        """Agents ``agents`` of rows ``rows`` moved to ``cells`` and read ``values``."""
        self.filt.update(rows, cells, values, self.fpr[agents], self.fnr[agents])

    def update(self, rows: ArrayLike, cells: ArrayLike, readings: ArrayLike,
               fpr: float | np.ndarray, fnr: float | np.ndarray) -> np.ndarray:
        return self.filt.update(rows, cells, readings, fpr, fnr)

    def step(self, rows: ArrayLike, controls: Mapping[str, ArrayLike],
             evidence: Mapping[str, ArrayLike]) -> np.ndarray:
        """One slice of each row's agent: the one action moves it to that cell (``move_cell_i``
        is state ``i`` of the fast path's models), the one reading is read there."""
        if len(controls) != 1 or len(evidence) != 1:
            raise ValueError("the grid team beliefs step with one action and one reading per row")
        picked = np.asarray(rows, dtype=np.int64)
        cells = np.broadcast_to(np.asarray(next(iter(controls.values())), dtype=np.int64), picked.shape)
        if (cells >= self.n).any():
            raise ValueError(f"actions must move to a cell (0..{self.n - 1}), got {cells.max()}")
        values = np.broadcast_to(np.asarray(next(iter(evidence.values())), dtype=np.int64), picked.shape)
        agents = picked % len(self.fpr)
        return self.filt.update(picked, cells, values, self.fpr[agents], self.fnr[agents])

    def log_joints(self, rows: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        return self.filt.log_joints(rows)

    def most_probable_cells(self, rows: ArrayLike | None = None) -> np.ndarray:
        return self.filt.most_probable_cells(rows)

    def exclude(self, rows: ArrayLike, cells: ArrayLike) -> None:
        self.filt.exclude(rows, cells)


class ExactBeliefs(_TeamRows):
    """Agent ``a``'s beliefs in all runs as one :class:`BatchExactFilter` of its model."""

    kind = FilterKind.EXACT

    def __init__(self, models: tuple[TwoTBN, ...], runs: int, starts: np.ndarray,
                 prior: np.ndarray | None) -> None:
        filters: list[BatchExactFilter | BatchParticleFilter] = []
        for a, model in enumerate(models):
            assert model.layout is not None
            location = model.layout.locations[0]
            filters.append(BatchExactFilter(model, runs, initial={location: starts[:, a]},
                                            prior=prior))
        self._setup(models, runs, filters)

    def _setup(self, models: tuple[TwoTBN, ...], runs: int,
               filters: list[BatchExactFilter | BatchParticleFilter]) -> None:
        self.models = models
        self.A = len(models)
        self.filters = filters
        self.runs = runs * self.A
        self.n = models[0].layout.grid.n_cells if models[0].layout is not None else 0
        self.prior_log_odds = np.stack([f.prior_log_odds for f in self.filters], axis=1).ravel()
        self._sensors = [m.transition_cpd(m.layout.readings[0]) for m in models if m.layout]
        self.fpr = np.array([s.fpr if isinstance(s, BinarySensorCPD) else np.nan for s in self._sensors])
        self.fnr = np.array([s.fnr if isinstance(s, BinarySensorCPD) else np.nan for s in self._sensors])

    def _all(self, rows: ArrayLike | None) -> np.ndarray:
        return np.arange(self.runs) if rows is None else np.asarray(rows, dtype=np.int64)

    def _split(self, rows: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """``(agent, positions in rows, runs)`` per agent present in ``rows``."""
        agents, runs = rows % self.A, rows // self.A
        return [(a, np.flatnonzero(agents == a), runs[agents == a]) for a in range(self.A)
                if (agents == a).any()]

    def _gather(self, rows: ArrayLike | None, method: str, width: int | None) -> np.ndarray:
        picked = self._all(rows)
        out = np.empty((len(picked), width)) if width else np.empty(len(picked))
        for a, where, runs in self._split(picked):
            out[where] = getattr(self.filters[a], method)(runs)
        return out

    @property
    def log_evidence(self) -> np.ndarray:
        return np.stack([f.log_evidence for f in self.filters], axis=1).ravel()

    def predicted_belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        return self._gather(rows, "predicted_belief", self.n + 1)

    def belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        return self._gather(rows, "belief", self.n + 1)

    def p_present(self, rows: ArrayLike | None = None) -> np.ndarray:
        return self._gather(rows, "p_present", None)

    def known(self, rows: ArrayLike | None = None) -> dict[str, np.ndarray]:
        """The agents' known variables, keyed by their own models' names."""
        picked = self._all(rows)
        out: dict[str, np.ndarray] = {}
        for a, where, runs in self._split(picked):
            for name, values in self.filters[a].known(runs).items():
                out.setdefault(name, np.full(len(picked), -1, dtype=np.int64))[where] = values
        return out

    def observe(self, rows: np.ndarray, agents: np.ndarray, cells: np.ndarray, values: np.ndarray,
                evidence: Mapping[str, np.ndarray] | None = None) -> None:
        """Agents ``agents`` of rows ``rows`` moved to ``cells`` and read ``values`` (plus any
        other evidence of their models): one slice of each agent's model."""
        for a, where, runs in self._split(rows):
            model = self.models[a]
            assert model.layout is not None
            seen = {model.layout.readings[0]: values[where]}
            for name, value in (evidence or {}).items():
                seen[name] = value[where]
            self.filters[a].step(runs, {model.layout.actions[0]: cells[where]}, seen)

    def step(self, rows: ArrayLike, controls: Mapping[str, ArrayLike],
             evidence: Mapping[str, ArrayLike]) -> np.ndarray:
        """One slice of each row's agent model (controls and evidence by its model's names)."""
        picked = self._all(rows)
        out = np.empty(len(picked))
        for a, where, runs in self._split(picked):
            out[where] = self.filters[a].step(
                runs, {n: np.broadcast_to(np.asarray(v), picked.shape)[where] for n, v in controls.items()},
                {n: np.broadcast_to(np.asarray(v), picked.shape)[where] for n, v in evidence.items()})
        return out

    def update(self, rows: ArrayLike, cells: ArrayLike, readings: ArrayLike,
               fpr: float | np.ndarray, fnr: float | np.ndarray) -> np.ndarray:
        picked = self._all(rows)
        cells = np.broadcast_to(np.asarray(cells, dtype=np.int64), picked.shape)
        readings = np.broadcast_to(np.asarray(readings, dtype=np.int64), picked.shape)
        fpr = np.broadcast_to(np.asarray(fpr, dtype=float), picked.shape)
        fnr = np.broadcast_to(np.asarray(fnr, dtype=float), picked.shape)
        if np.isnan(fpr).any() or np.isnan(fnr).any():
            raise ValueError("agents can share readings only of binary detectors at known cells")
        out = np.empty(len(picked))
        for a, where, runs in self._split(picked):
            out[where] = self.filters[a].update(runs, cells[where], readings[where], fpr[where],
                                                fnr[where])
        return out

    def log_joints(self, rows: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        picked = self._all(rows)
        present, absent = np.empty(len(picked)), np.empty(len(picked))
        for a, where, runs in self._split(picked):
            present[where], absent[where] = self.filters[a].log_joints(runs)
        return present, absent

    def most_probable_cells(self, rows: ArrayLike | None = None) -> np.ndarray:
        picked = self._all(rows)
        out = np.empty(len(picked), dtype=np.int64)
        for a, where, runs in self._split(picked):
            out[where] = self.filters[a].most_probable_cells(runs)
        return out

    def exclude(self, rows: ArrayLike, cells: ArrayLike) -> None:
        picked = self._all(rows)
        cells = np.asarray(cells, dtype=np.int64)
        for a, where, runs in self._split(picked):
            self.filters[a].exclude(runs, cells[where])


class ParticleBeliefs(ExactBeliefs):
    """Agent ``a``'s beliefs in all runs as one :class:`BatchParticleFilter` of its model, with
    ``particles`` particles per run; the interface of :class:`ExactBeliefs`.

    ``rng`` drives propagation and resampling only, so the strategies' random stream is the
    same whichever filter runs.
    """

    kind = FilterKind.PARTICLE

    def __init__(self, models: tuple[TwoTBN, ...], runs: int, starts: np.ndarray,
                 prior: np.ndarray | None, particles: int, rng: np.random.Generator) -> None:
        filters: list[BatchExactFilter | BatchParticleFilter] = []
        for a, model in enumerate(models):
            assert model.layout is not None
            location = model.layout.locations[0]
            filters.append(BatchParticleFilter(model, runs, particles, rng,
                                               initial={location: starts[:, a]}, prior=prior))
        self._setup(models, runs, filters)


def particle_rng(seed: int, stream: tuple[int, ...], block: int) -> np.random.Generator:
    """The particle filters' own stream of a block (apart from the world's and the search's)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(*stream, block, 2)))


def __getattr__(name: str) -> Any:
    # The name before this release (one more release, with a DeprecationWarning).
    if name == "GridBeliefs":
        warnings.warn("rocsafe_dbn.simulation.beliefs.GridBeliefs is deprecated; use "
                      "StaticTargetBeliefs", DeprecationWarning, stacklevel=2)
        return StaticTargetBeliefs
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
