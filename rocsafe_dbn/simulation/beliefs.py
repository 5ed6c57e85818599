"""The agents' beliefs in the engine: one interface over the two filters a model can get.

Row ``r * A + a`` is agent ``a`` of run ``r``. :class:`GridBeliefs` keeps them as rows of one
:class:`~rocsafe_dbn.inference.BatchGridFilter` (a static single target, known positions: O(1)
per reading); :class:`ExactBeliefs` as one :class:`~rocsafe_dbn.inference.BatchExactFilter` per
agent (any declared search model); :class:`ParticleBeliefs` as one
:class:`~rocsafe_dbn.inference.BatchParticleFilter` per agent (models too large for the exact
joint). All read the sensor's rates from the agents' model CPDs.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from rocsafe_dbn.inference import BatchExactFilter, BatchGridFilter, BatchParticleFilter, FilterKind
from rocsafe_dbn.models.cpds import BinarySensorCPD
from rocsafe_dbn.models.network import TwoTBN


class GridBeliefs:
    """Every agent's belief as a row of one :class:`BatchGridFilter`."""

    kind = FilterKind.GRID

    def __init__(self, prior: np.ndarray, sensors: tuple[BinarySensorCPD | None, ...]) -> None:
        if any(s is None for s in sensors):
            raise ValueError("the grid fast path needs each agent's binary sensor CPD")
        self.filt = BatchGridFilter(prior)
        self.n = prior.shape[1] - 1
        self.fpr = np.array([s.fpr for s in sensors if s is not None])
        self.fnr = np.array([s.fnr for s in sensors if s is not None])
        self.prior_log_odds = self.filt.prior_log_odds.copy()

    def strategy_belief(self, rows: np.ndarray) -> np.ndarray:
        return self.filt.belief(rows)

    def belief(self, rows: np.ndarray) -> np.ndarray:
        return self.filt.belief(rows)

    def observe(self, rows: np.ndarray, agents: np.ndarray, cells: np.ndarray, values: np.ndarray,
                evidence: Mapping[str, np.ndarray] | None = None) -> None:
        self.filt.update(rows, cells, values, self.fpr[agents], self.fnr[agents])

    def share(self, rows: np.ndarray, readers: np.ndarray, cells: np.ndarray,
              values: np.ndarray) -> None:
        self.filt.update(rows, cells, values, self.fpr[readers], self.fnr[readers])

    def log_joints(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.filt.log_joints(rows)

    def most_probable(self, rows: np.ndarray) -> np.ndarray:
        return np.argmax(self.filt.log_weights(rows)[:, : self.n], axis=1)

    def exclude(self, rows: np.ndarray, cells: np.ndarray) -> None:
        self.filt.exclude(rows, cells)


class ExactBeliefs:
    """Agent ``a``'s beliefs in all runs as one :class:`BatchExactFilter` of its model."""

    kind = FilterKind.EXACT

    def __init__(self, models: tuple[TwoTBN, ...], runs: int, starts: np.ndarray,
                 prior: np.ndarray | None) -> None:
        self.models = models
        self.A = len(models)
        self.filters: list[BatchExactFilter | BatchParticleFilter] = []
        for a, model in enumerate(models):
            assert model.layout is not None
            location = model.layout.locations[0]
            self.filters.append(BatchExactFilter(model, runs, initial={location: starts[:, a]},
                                                 prior=prior))
        self.n = models[0].layout.grid.n_cells if models[0].layout is not None else 0
        self.prior_log_odds = np.stack([f.prior_log_odds for f in self.filters], axis=1).ravel()
        self._sensors = [m.transition_cpd(m.layout.readings[0]) for m in models if m.layout]

    def _split(self, rows: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """``(agent, positions in rows, runs)`` per agent present in ``rows``."""
        agents, runs = rows % self.A, rows // self.A
        return [(a, np.flatnonzero(agents == a), runs[agents == a]) for a in range(self.A)
                if (agents == a).any()]

    def _gather(self, rows: np.ndarray, method: str, width: int | None) -> np.ndarray:
        out = np.empty((len(rows), width)) if width else np.empty(len(rows))
        for a, where, runs in self._split(rows):
            out[where] = getattr(self.filters[a], method)(runs)
        return out

    def strategy_belief(self, rows: np.ndarray) -> np.ndarray:
        return self._gather(rows, "predicted_belief", self.n + 1)

    def belief(self, rows: np.ndarray) -> np.ndarray:
        return self._gather(rows, "belief", self.n + 1)

    def observe(self, rows: np.ndarray, agents: np.ndarray, cells: np.ndarray, values: np.ndarray,
                evidence: Mapping[str, np.ndarray] | None = None) -> None:
        for a, where, runs in self._split(rows):
            model = self.models[a]
            assert model.layout is not None
            seen = {model.layout.readings[0]: values[where]}
            for name, value in (evidence or {}).items():
                seen[name] = value[where]
            self.filters[a].step(runs, {model.layout.actions[0]: cells[where]}, seen)

    def share(self, rows: np.ndarray, readers: np.ndarray, cells: np.ndarray,
              values: np.ndarray) -> None:
        for a, where, runs in self._split(rows):
            for k in np.unique(readers[where]):
                sensor = self._sensors[int(k)]
                if not isinstance(sensor, BinarySensorCPD):
                    raise ValueError("agents can share readings only of binary detectors at "
                                     "known cells")
                pick = where[readers[where] == k]
                self.filters[a].apply_reading(rows[pick] // self.A, cells[pick], values[pick], sensor)

    def log_joints(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        present, absent = np.empty(len(rows)), np.empty(len(rows))
        for a, where, runs in self._split(rows):
            present[where], absent[where] = self.filters[a].log_joints(runs)
        return present, absent

    def most_probable(self, rows: np.ndarray) -> np.ndarray:
        out = np.empty(len(rows), dtype=np.int64)
        for a, where, runs in self._split(rows):
            out[where] = self.filters[a].most_probable_cells(runs)
        return out

    def exclude(self, rows: np.ndarray, cells: np.ndarray) -> None:
        for a, where, runs in self._split(rows):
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
        self.models = models
        self.A = len(models)
        self.filters = []
        for a, model in enumerate(models):
            assert model.layout is not None
            location = model.layout.locations[0]
            self.filters.append(BatchParticleFilter(model, runs, particles, rng,
                                                    initial={location: starts[:, a]}, prior=prior))
        self.n = models[0].layout.grid.n_cells if models[0].layout is not None else 0
        self.prior_log_odds = np.stack([f.prior_log_odds for f in self.filters], axis=1).ravel()
        self._sensors = [m.transition_cpd(m.layout.readings[0]) for m in models if m.layout]


def particle_rng(seed: int, stream: tuple[int, ...], block: int) -> np.random.Generator:
    """The particle filters' own stream of a block (apart from the world's and the search's)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(*stream, block, 2)))
