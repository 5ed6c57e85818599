"""The truth of simulated runs, forward-sampled from a declared world model.

The world is a :class:`~rocsafe_dbn.models.TwoTBN` like the agents' models (by default a
static target read with the true sensor rates, :func:`~rocsafe_dbn.models.world_model`).
Slice 0 draws the targets (and whatever else the model holds) given each drone's start cell;
every step draws the next slice given the cells the drones were sent to: the targets move by
their transition CPDs, then each drone's reading is drawn from its sensor CPD given where it
really is. The agents only ever receive the evidence variables.
"""

from __future__ import annotations

import numpy as np

from rocsafe_dbn.inference.sampling import ForwardSampler, State
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import Role


class WorldRuns:
    """``R`` runs of a world model, advanced together (the engine's truth).

    Parameters
    ----------
    model:
        The declared world, with a hypothesis (its target variables) and an agent layout.
    starts:
        ``(R, A)`` start cell of every drone of every run.
    rng:
        The stream slice 0 is drawn from (the world stream of a block).
    sampler:
        The model's :class:`ForwardSampler`, if one is at hand (it is derived once per model).
    """

    def __init__(self, model: TwoTBN, starts: np.ndarray, rng: np.random.Generator,
                 sampler: ForwardSampler | None = None) -> None:
        if model.layout is None or model.hypothesis is None:
            raise ValueError(f"world model {model.name!r} needs a hypothesis and an agent layout")
        self.model = model
        self.layout = model.layout
        self.sampler = sampler or ForwardSampler(model)
        self.n_cells = self.layout.grid.n_cells
        self._targets = model.hypothesis.variables
        self._absent = model.hypothesis.absent
        self._hidden = model.names(Role.HIDDEN)
        starts = np.asarray(starts, dtype=np.int64)
        fixed = {loc: starts[:, a] for a, loc in enumerate(self.layout.locations)}
        self.state: State = self.sampler.initial(len(starts), rng, fixed=fixed)

    def targets(self, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """``(m, T)`` the targets' cells now (-1 where a target is absent)."""
        cells = np.stack([self.state[t][rows] for t in self._targets], axis=1)
        return np.where(cells == self._absent, -1, cells)

    def locations(self, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """``(m, A)`` each drone's cell (its layout location)."""
        return np.stack([self.state[loc][rows] for loc in self.layout.locations], axis=1)

    def step(self, rows: np.ndarray, moves: np.ndarray, rng: np.random.Generator) -> State:
        """Advance runs ``rows`` one slice with drone ``a`` sent to ``moves[:, a]``.

        Returns the new slice of those runs (every variable, evidence included).
        """
        previous = {name: self.state[name][rows] for name in self._hidden}
        controls = {action: moves[:, a] for a, action in enumerate(self.layout.actions)}
        now = self.sampler.step(previous, controls, rng)
        for name in self._hidden:
            self.state[name][rows] = now[name]
        return now

    def readings(self, now: State) -> np.ndarray:
        """``(m, A)`` each drone's reading in a slice returned by :meth:`step`."""
        return np.stack([now[r] for r in self.layout.readings], axis=1)
