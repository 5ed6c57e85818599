"""Forward (ancestral) sampling of a declared 2-TBN, batched over independent runs.

Every variable of a slice is drawn from its own CPD given its parents' sampled states, in the
slice's topological order, so the sampler needs nothing but the declaration: a moving target,
a hidden own position, a battery, a radiation source are sampled by the same code. The
simulator draws each run's truth with it, and a particle filter can propagate particles with it.

States are ``(R,)`` int64 arrays, one per variable; controls are given, never sampled.

Examples
--------
>>> import numpy as np
>>> from rocsafe_dbn.models import search_model
>>> sampler = ForwardSampler(search_model(3, 3, fpr=0.2, fnr=0.15))
>>> rng = np.random.default_rng(0)
>>> state = sampler.initial(4, rng, fixed={"AgentLoc": 0})
>>> state = sampler.step(state, {"Action": np.array([4, 4, 4, 4])}, rng)
>>> state["AgentLoc"].tolist(), sorted(state)[-1]
([4, 4, 4, 4], 'TargetLoc')
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import Role, split_reference

State = dict[str, np.ndarray]


class ForwardSampler:
    """Draws slices of ``model`` for ``R`` runs at once.

    Each stochastic CPD takes one uniform per run and variable, in the slice's topological
    order (parents first, ties in declaration order), so a run's variates depend only on the
    number of runs drawn together and the model.
    """

    def __init__(self, model: TwoTBN) -> None:
        self.model = model
        self._initial_order = [model.initial_cpd(n) for n in model.slice_order("initial")]
        self._transition_order = [model.transition_cpd(n) for n in model.slice_order("transition")]
        self.controls = model.names(Role.CONTROL)
        self.evidence = model.names(Role.EVIDENCE)

    def initial(self, runs: int, rng: np.random.Generator,
                fixed: Mapping[str, ArrayLike] | None = None) -> State:
        """Slice 0 (hidden variables only) for ``runs`` runs.

        ``fixed`` sets chosen variables (a state per run, or one for all) instead of drawing
        them, for example a drone's start cell; their children are drawn given those states.
        """
        fixed_states = self._fixed(fixed, runs)
        state: State = {}
        for cpd in self._initial_order:
            if cpd.variable in fixed_states:
                state[cpd.variable] = fixed_states[cpd.variable]
            else:
                state[cpd.variable] = cpd.sample([state[p] for p in cpd.parents], runs, rng)
        return state

    def step(self, previous: Mapping[str, np.ndarray], controls: Mapping[str, ArrayLike],
             rng: np.random.Generator, fixed: Mapping[str, ArrayLike] | None = None) -> State:
        """Slice ``t`` (hidden and evidence variables) given slice ``t-1`` and the controls.

        ``previous`` needs the hidden variables of slice ``t-1``; ``controls`` a state per run
        for every control variable. The result holds the controls too.
        """
        runs = len(next(iter(previous.values()))) if previous else 0
        missing = set(self.controls) - set(controls)
        if missing:
            raise ValueError(f"no value given for the control variable(s) {sorted(missing)}")
        now: State = {name: np.broadcast_to(np.asarray(value, dtype=np.int64), (runs,)).copy()
                      for name, value in controls.items()}
        fixed_states = self._fixed(fixed, runs)
        for cpd in self._transition_order:
            if cpd.variable in fixed_states:
                now[cpd.variable] = fixed_states[cpd.variable]
                continue
            parents = []
            for parent in cpd.parents:
                name, lag = split_reference(parent)
                parents.append(previous[name] if lag else now[name])
            now[cpd.variable] = cpd.sample(parents, runs, rng)
        return now

    def _fixed(self, fixed: Mapping[str, ArrayLike] | None, runs: int) -> State:
        states: State = {}
        by_name = self.model.by_name
        for name, value in (fixed or {}).items():
            if name not in by_name:
                raise ValueError(f"no variable {name!r} in model {self.model.name!r}")
            array = np.broadcast_to(np.asarray(value, dtype=np.int64), (runs,)).copy()
            card = by_name[name].cardinality
            if array.size and (array.min() < 0 or array.max() >= card):
                raise ValueError(f"states of {name!r} must lie in 0..{card - 1}")
            states[name] = array
        return states
