"""The generic exact filter batched over independent runs: one declared model, ``R`` beliefs.

This is :class:`~rocsafe_dbn.inference.exact.ExactFilter`'s forward pass with a leading run
axis, for the Monte Carlo engine on models the static-target fast path cannot take (a moving target, a
hidden own position, a battery). Rows are advanced in groups that share the same transition
operator and evidence factor (the known values they depend on), so a step costs a few array
operations per distinct group, not per run. Beliefs are renormalised every step and each step
returns its log normaliser, as in the single filter.

Axis conventions: ``joint`` is ``(R, *shape)`` over the tracked hidden variables in
:attr:`LoweredModel.tracked` order; known variables are ``(R,)`` int arrays.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from rocsafe_dbn.inference.lowering import LoweredModel, check_exact_size
from rocsafe_dbn.inference.ties import first_best
from rocsafe_dbn.models.cpds import BinarySensorCPD, StaticCPD, TransitionCPD
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import split_reference


class BatchExactFilter:
    """``R`` exact filters of one declared model with a hypothesis (a presence question).

    Parameters
    ----------
    model:
        Any declared :class:`TwoTBN` with a :class:`~rocsafe_dbn.models.Hypothesis` whose
        (single) variable moves by its own previous state only (static or a transition matrix).
    runs:
        Number of independent beliefs ``R``.
    initial:
        Slice-0 states that override B0, one per run or one for all (a drone's start cell).
    prior:
        Optional ``(R, card)`` prior over the hypothesis variable, replacing its B0 row by row
        (for example a Gaussian centred on each run's target: the experimenter's knowledge).

    Examples
    --------
    >>> from rocsafe_dbn.models import search_model
    >>> f = BatchExactFilter(search_model(2, 2, fpr=0.2, fnr=0.15), runs=3)
    >>> _ = f.step(np.arange(3), {"Action": [1, 1, 2]}, {"SensorReading": [1, 0, 1]})
    >>> f.p_present(np.arange(3)).round(4).tolist()  # row 1: 0.31875 / (0.31875 + 0.5 * 0.8)
    [0.6444, 0.4435, 0.6444]
    """

    def __init__(self, model: TwoTBN, runs: int, initial: Mapping[str, ArrayLike] | None = None,
                 prior: np.ndarray | None = None) -> None:
        if model.hypothesis is None or len(model.hypothesis.variables) != 1:
            raise ValueError(f"model {model.name!r} needs a hypothesis on one variable "
                             "(target present or absent) to be searched with")
        self.model = model
        self.runs = int(runs)
        overrides = {name: np.broadcast_to(np.asarray(value, dtype=np.int64), (self.runs,)).copy()
                     for name, value in (initial or {}).items()}
        self.lowered = LoweredModel(model, {name: int(v[0]) for name, v in overrides.items()})
        lowered = self.lowered
        check_exact_size(lowered, self.runs)
        self.target = model.hypothesis.variables[0]
        self.absent = model.hypothesis.absent
        self._target_axis = lowered.axis(self.target) + 1
        cpd = model.transition_cpd(self.target)
        if not isinstance(cpd, (StaticCPD, TransitionCPD)):
            raise ValueError(f"the batched filter needs {self.target!r} to move by its own previous "
                             f"state only (static or a transition matrix), got a {cpd.kind} CPD")
        self._target_motion = cpd if isinstance(cpd, TransitionCPD) else None
        self._transition_order = [n for n in model.slice_order("transition") if n in lowered.known]
        self._known = self._initial_known(overrides)
        self.joint = self._initial_joint(overrides, prior)
        self.log_evidence = np.zeros(self.runs)
        self.prior_log_odds = self._log_odds(np.arange(self.runs))

    @property
    def compiled(self) -> LoweredModel:
        """Deprecated: :attr:`lowered` (the model lowered to arrays)."""
        warnings.warn(f"{type(self).__name__}.compiled is deprecated; use .lowered",
                      DeprecationWarning, stacklevel=2)
        return self.lowered

    # ---- slice 0 ------------------------------------------------------------------------

    def _initial_known(self, overrides: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        scalar = self.lowered.initial_known()
        known = {name: np.full(self.runs, value, dtype=np.int64) for name, value in scalar.items()}
        for name in self.model.slice_order("initial"):
            if name not in known:
                continue
            if name in overrides:
                known[name] = overrides[name]
                continue
            cpd = self.model.initial_cpd(name)
            if cpd.deterministic and cpd.parents:
                known[name] = cpd.sample([known[p] for p in cpd.parents], self.runs,
                                         np.random.default_rng(0))  # deterministic: draws nothing
        return known

    def _initial_joint(self, overrides: Mapping[str, np.ndarray], prior: np.ndarray | None) -> np.ndarray:
        lowered = self.lowered
        joint = np.empty((self.runs, *lowered.shape))
        # The prior differs between rows only if an overridden variable is tracked or is read
        # by a tracked variable's B0 CPD (a drone that knows its start cell, say).
        read = {p for t in lowered.tracked for p in self.model.initial_cpd(t).parents}
        varying = [n for n in overrides if n in lowered.tracked or n in read]
        if varying:
            keys = np.stack([overrides[n] for n in varying], axis=1)
            unique, inverse = np.unique(keys, axis=0, return_inverse=True)
            for g, key in enumerate(unique):
                values = {n: int(v) for n, v in zip(varying, key)}
                fixed = {n: int(overrides[n][0]) for n in overrides if n not in values}
                joint[inverse.ravel() == g] = LoweredModel(self.model, {**fixed, **values}).prior()
        else:
            joint[:] = lowered.prior()
        if prior is not None:
            prior = np.asarray(prior, dtype=float)
            card = lowered.cards[self.target]
            if prior.shape != (self.runs, card):
                raise ValueError(f"prior must have shape ({self.runs}, {card}), got {prior.shape}")
            marginal = self._marginal(joint)
            # Replace P(target) and keep P(others | target): reweight along the target axis.
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(marginal > 0, prior / marginal, 0.0)
            if (prior[marginal == 0] > 0).any():
                raise ValueError("the prior puts mass on target states the model rules out")
            joint = joint * self._along_target(ratio)
            joint /= joint.reshape(self.runs, -1).sum(axis=1).reshape((-1,) + (1,) * len(lowered.shape))
        return joint

    # ---- filtering ----------------------------------------------------------------------

    def step(self, rows: ArrayLike, controls: Mapping[str, ArrayLike],
             evidence: Mapping[str, ArrayLike]) -> np.ndarray:
        """Advance rows ``rows`` one slice with per-row controls and evidence.

        Returns the ``(m,)`` log normalisers ``log P(e_t | e_1:t-1, u_1:t)``.
        """
        rows = np.asarray(rows, dtype=np.int64)
        m = len(rows)
        lowered = self.lowered
        missing = set(lowered.controls) - set(controls)
        if missing:
            raise ValueError(f"no value given for the control variable(s) {sorted(missing)}")
        now = {name: np.broadcast_to(np.asarray(v, dtype=np.int64), (m,)).copy()
               for name, v in controls.items()}
        previous = {name: values[rows] for name, values in self._known.items()}
        for name in self._transition_order:
            cpd = self.model.transition_cpd(name)
            parents = [previous[b] if lag else now[b]
                       for b, lag in (split_reference(p) for p in cpd.parents)]
            now[name] = cpd.sample(parents, m, np.random.default_rng(0))  # deterministic
        predicted = self._predict(rows, previous, now)
        values = {name: np.broadcast_to(np.asarray(v, dtype=np.int64), (m,))
                  for name, v in evidence.items()}
        unknown = set(values) - set(lowered.evidence)
        if unknown:
            raise ValueError(f"{sorted(unknown)} are not evidence variables; evidence: "
                             f"{list(lowered.evidence)}")
        for name, value in values.items():
            predicted *= self._evidence_factor(name, value, now)
        for name in self._known:
            self._known[name][rows] = now[name]
        return self._normalise(rows, predicted)

    def _predict(self, rows: np.ndarray, previous: Mapping[str, np.ndarray],
                 now: Mapping[str, np.ndarray]) -> np.ndarray:
        lowered = self.lowered
        keys = self._operator_keys(previous, now, len(rows))
        if keys.shape[1] == 0:
            first = {n: int(v[0]) for n, v in previous.items()} if len(rows) else {}
            first_now = {n: int(v[0]) for n, v in now.items()} if len(rows) else {}
            return lowered.transition(first, first_now).forward_batch(self.joint[rows])
        predicted = np.empty((len(rows), *lowered.shape))
        unique, inverse = np.unique(keys, axis=0, return_inverse=True)
        inverse = inverse.ravel()
        for g in range(len(unique)):
            members = np.flatnonzero(inverse == g)
            i = members[0]
            operator = lowered.transition({n: int(v[i]) for n, v in previous.items()},
                                           {n: int(v[i]) for n, v in now.items()})
            predicted[members] = operator.forward_batch(self.joint[rows[members]])
        return predicted

    def _operator_keys(self, previous: Mapping[str, np.ndarray], now: Mapping[str, np.ndarray],
                       m: int) -> np.ndarray:
        """Per row, the known values the tracked variables' transition CPDs read."""
        columns = []
        fixed = set(self.lowered.known) | set(self.lowered.controls)
        for name in self.lowered.tracked:
            for parent in self.model.transition_cpd(name).parents:
                base, lag = split_reference(parent)
                if base in fixed:
                    columns.append((previous if lag else now)[base])
        return np.stack(columns, axis=1) if columns else np.zeros((m, 0), dtype=np.int64)

    def _evidence_factor(self, name: str, value: np.ndarray, now: Mapping[str, np.ndarray]) -> np.ndarray:
        """``P(e | X_t, known)`` per row, broadcastable to ``(m, *shape)``."""
        lowered = self.lowered
        cpd = self.model.transition_cpd(name)
        m = len(value)
        if isinstance(cpd, BinarySensorCPD) and cpd.location in now and cpd.targets == (self.target,):
            return self._binary_factor(cpd, value, now[cpd.location])
        known_parents = [split_reference(p)[0] for p in cpd.parents if split_reference(p)[0] in now]
        keys = np.stack([value, *(now[p] for p in known_parents)], axis=1)
        unique, inverse = np.unique(keys, axis=0, return_inverse=True)
        inverse = inverse.ravel()
        by_key: list[np.ndarray] = []
        for key in unique:
            one = lowered.likelihood(dict(zip(known_parents, (int(k) for k in key[1:]))),
                                      {name: int(key[0])})
            assert one is not None  # one evidence variable given
            by_key.append(one)
        factors = np.stack(by_key)
        return factors[inverse].reshape((m, *factors.shape[1:]))

    def update(self, rows: ArrayLike, cells: ArrayLike, readings: ArrayLike,
               fpr: float | np.ndarray, fnr: float | np.ndarray) -> np.ndarray:
        """Condition rows on a binary reading at target states ``cells`` of this slice (no
        transition) by a detector of rates ``fpr``/``fnr`` (scalars or one per row); returns
        the ``(m,)`` log normalisers."""
        rows = np.asarray(rows, dtype=np.int64)
        cells = np.asarray(cells, dtype=np.int64)
        one = np.asarray(readings, dtype=np.int64) == 1
        fpr = np.broadcast_to(np.asarray(fpr, dtype=float), rows.shape)
        fnr = np.broadcast_to(np.asarray(fnr, dtype=float), rows.shape)
        hit = np.where(one, 1.0 - fnr, fnr)
        miss = np.where(one, fpr, 1.0 - fpr)
        card = self.lowered.cards[self.target]
        factor = np.where(np.arange(card)[None, :] == cells[:, None], hit[:, None], miss[:, None])
        return self._normalise(rows, self.joint[rows] * self._along_target(factor))

    def apply_reading(self, rows: ArrayLike, cells: ArrayLike, readings: ArrayLike,
                      sensor: BinarySensorCPD) -> np.ndarray:
        """Condition rows on a reading of ``sensor`` at known cells of this slice (another
        agent's reading of the same step); no transition. Returns the log normalisers."""
        rows = np.asarray(rows, dtype=np.int64)
        if sensor.targets != (self.target,):
            raise ValueError(f"a reading shared between agents must be about {self.target!r}")
        value = np.asarray(readings, dtype=np.int64)
        factor = self._binary_factor(sensor, value, np.asarray(cells, dtype=np.int64))
        return self._normalise(rows, self.joint[rows] * factor)

    def _binary_factor(self, sensor: BinarySensorCPD, value: np.ndarray,
                       location: np.ndarray) -> np.ndarray:
        """The binary detector's likelihood per row, a reading at a known location, O(card)."""
        cell = np.asarray(sensor.match, dtype=np.int64)[location]
        one = value == 1
        hit = np.where(one, 1.0 - sensor.fnr, sensor.fnr)
        miss = np.where(one, sensor.fpr, 1.0 - sensor.fpr)
        card = self.lowered.cards[self.target]
        factor = np.where(np.arange(card)[None, :] == cell[:, None], hit[:, None], miss[:, None])
        return self._along_target(factor)

    def _normalise(self, rows: np.ndarray, updated: np.ndarray) -> np.ndarray:
        total = updated.reshape(len(rows), -1).sum(axis=1)
        if not (total > 0).all():
            bad = int(rows[np.argmin(total > 0)])
            raise ValueError(f"the evidence of run {bad} has zero probability under the model")
        self.joint[rows] = updated / total.reshape((-1,) + (1,) * (updated.ndim - 1))
        log_total = np.log(total)
        self.log_evidence[rows] += log_total
        return log_total

    # ---- the search's questions ---------------------------------------------------------

    def _along_target(self, values: np.ndarray) -> np.ndarray:
        """``(m, card)`` values shaped to broadcast along the target axis of ``(m, *shape)``."""
        shape = [values.shape[0]] + [1] * len(self.lowered.shape)
        shape[self._target_axis] = values.shape[1]
        return values.reshape(shape)

    def _marginal(self, joint: np.ndarray) -> np.ndarray:
        axes = tuple(a for a in range(1, joint.ndim) if a != self._target_axis)
        return joint.sum(axis=axes) if axes else joint

    def _rows(self, rows: ArrayLike | None) -> np.ndarray:
        return np.arange(self.runs) if rows is None else np.asarray(rows, dtype=np.int64)

    def belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m, card)`` filtered marginal of the hypothesis variable (``absent`` last for the
        search models)."""
        return self._marginal(self.joint[self._rows(rows)])

    def known(self, rows: ArrayLike | None = None) -> dict[str, np.ndarray]:
        """The known (deterministic given controls) hidden variables' states, ``(m,)`` each (a
        method: it was a dict attribute before this release)."""
        picked = self._rows(rows)
        return {name: values[picked].copy() for name, values in self._known.items()}

    def predicted_belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m, card)`` the hypothesis variable one step ahead, ``P(X_{t+1} | e_1:t)``: what a
        strategy chooses the next cell from."""
        belief = self.belief(rows)
        if self._target_motion is None:
            return belief
        return (self._target_motion.matrix @ belief.T).T

    def marginal(self, name: str, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m, card)`` filtered marginal of any hidden variable (one-hot for a known one)."""
        rows = self._rows(rows)
        if name in self._known:
            return np.eye(self.lowered.cards[name])[self._known[name][rows]]
        axis = self.lowered.axis(name) + 1
        joint = self.joint[rows]
        return joint.sum(axis=tuple(a for a in range(1, joint.ndim) if a != axis))

    def _log_odds(self, rows: np.ndarray) -> np.ndarray:
        present, absent = self.log_joints(rows)
        return present - absent

    def log_joints(self, rows: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(log P(e, present), log P(e, absent))`` per row: what the SPRT reads."""
        rows = self._rows(rows)
        belief = self.belief(rows)
        absent = belief[:, self.absent]
        present = belief.sum(axis=1) - absent
        with np.errstate(divide="ignore"):
            return self.log_evidence[rows] + np.log(present), self.log_evidence[rows] + np.log(absent)

    def p_present(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m,)`` posterior probability of presence."""
        belief = self.belief(rows)
        return 1.0 - belief[:, self.absent] / belief.sum(axis=1)

    def most_probable_cells(self, rows: ArrayLike | None = None) -> np.ndarray:
        """Per row, the most probable target state other than ``absent`` (ties, within
        :data:`~rocsafe_dbn.inference.ties.TIE_RTOL`: the lowest index)."""
        belief = self.belief(rows).copy()
        belief[:, self.absent] = -np.inf
        return first_best(belief)

    def exclude(self, rows: ArrayLike, cells: ArrayLike) -> None:
        """Condition rows on "no target at ``cells``" (the sequential search's restart)."""
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size == 0:
            return
        card = self.lowered.cards[self.target]
        keep = np.arange(card)[None, :] != np.asarray(cells, dtype=np.int64)[:, None]
        self._normalise(rows, self.joint[rows] * self._along_target(keep.astype(float)))
