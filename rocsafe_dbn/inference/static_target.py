"""The static-target fast path: one static target, known agent positions, binary detectors (docs/concepts/filters.md).

A reading ``r`` at cell ``a`` multiplies the belief of ``a`` by ``hit = P(r | target at a)``
and every other state (other cells and ``absent``) by ``miss = P(r | not at a)``. Keeping
unnormalised log-weights ``w`` with a global offset, that is one change,
``w[a] += log(hit / miss)`` and ``offset += log(miss)``, plus an O(1) update of a running
total of the cells' weights. So one reading costs O(1) whatever the grid size, and

    log P(e_1:t, X = i) = w[i] + offset,      log P(e_1:t) = offset + log sum_i exp(w[i]).

Precision: the running total loses accuracy only through cancellation, when the weight
removed from it is large against what remains. The filter keeps a bound on the relative
error so accrued and recomputes the total exactly (O(n)) as soon as it passes
``RECOMPUTE_TOLERANCE``, and rebases the weights when one grows far past the reference.
This is the toolkit's own algorithm (no library offers it); tests prove it equal to
:class:`~rocsafe_dbn.inference.exact.ExactFilter` and to brute force.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from rocsafe_dbn.inference.lowering import LoweredModel
from rocsafe_dbn.inference.ties import first_best
from rocsafe_dbn.models.cpds import BinarySensorCPD, StaticCPD
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import Role, split_reference

EPS = np.finfo(float).eps
RECOMPUTE_TOLERANCE = 1e-10  # bound on the running total's relative error before recomputing
REBASE_GAP = 64.0  # recompute when a weight exceeds the reference by this much (e^64 < 1e28)
# Rebase when the cells' total falls this far below the reference, long before it could become
# subnormal (below 2.2e-308, where it loses digits): after many readings of 0 everywhere.
TINY_TOTAL = math.exp(-REBASE_GAP)


def static_target_sensors(model: TwoTBN) -> tuple[LoweredModel, list[BinarySensorCPD]]:
    """Check that ``model`` fits the fast path; return its lowered form and sensor CPDs."""
    lowered = LoweredModel(model)
    hypothesis = model.hypothesis
    if model.layout is None or hypothesis is None or len(hypothesis.variables) != 1:
        raise ValueError(f"model {model.name!r} is not a single-target search model")
    target = hypothesis.variables[0]
    if lowered.tracked != (target,):
        raise ValueError(
            f"the static-target fast path needs {target!r} as the only unknown variable; model "
            f"{model.name!r} also tracks {[n for n in lowered.tracked if n != target]}"
        )
    if not isinstance(model.transition_cpd(target), StaticCPD):
        raise ValueError(f"the static-target fast path needs a static target; {target!r} moves (use ExactFilter)")
    sensors = []
    for reading in model.layout.readings:
        cpd = model.transition_cpd(reading)
        if not isinstance(cpd, BinarySensorCPD) or cpd.targets != (target,):
            raise ValueError(f"the static-target fast path needs binary sensors of {target!r}; {reading!r} is not one")
        sensors.append(cpd)
    if hypothesis.absent != model.variable(target).cardinality - 1:
        raise ValueError("the static-target fast path expects 'absent' as the last target state")
    return lowered, sensors


def _log(x: float) -> float:
    return math.log(x) if x > 0 else -math.inf


class StaticTargetFilter:
    """O(1)-per-reading exact filter of a static-target search model.

    Attributes match :class:`~rocsafe_dbn.inference.exact.ExactFilter`: :attr:`belief`
    (length ``n+1``, ``absent`` last), :attr:`p_present`, :attr:`log_evidence`,
    :attr:`log_joint_present`, :attr:`log_joint_absent`, :attr:`prior_log_odds`, and
    :attr:`most_probable_cell` (ties, within 1e-12 relative, go to the lowest index).

    Examples
    --------
    >>> from rocsafe_dbn.models import search_model
    >>> f = StaticTargetFilter(search_model(2, 2, fpr=0.2, fnr=0.15))
    >>> _ = f.update((0, 1), 1)
    >>> round(f.p_present, 4)  # (0.125*0.85 + 0.375*0.2) / (0.125*0.85 + 0.375*0.2 + 0.5*0.2)
    0.6444
    """

    def __init__(self, model: TwoTBN) -> None:
        lowered, sensors = static_target_sensors(model)
        self.model = model
        assert model.layout is not None  # static_target_sensors refuses a model without one
        self.grid = model.layout.grid
        self._sensors = [(cpd.fpr, cpd.fnr, cpd.match) for cpd in sensors]
        self._lowered = lowered
        self._known = lowered.initial_known()
        prior = lowered.prior()
        with np.errstate(divide="ignore"):
            self._w = np.log(prior)
        self.n = len(prior) - 1
        self._offset = 0.0
        self._recompute(rebase=True)
        self.prior_log_odds = self.log_joint_present - self.log_joint_absent
        self.readings = 0
        self.recomputations = 0

    def _recompute(self, rebase: bool) -> None:
        """Exact total (one vectorised pass); optionally rebase the weights to their maximum,
        folding the shift into the offset."""
        if rebase:
            top = float(np.max(self._w[: self.n])) if self.n else -np.inf
            if np.isfinite(top):
                self._w -= top
                self._offset += top
        self._total = float(np.exp(self._w[: self.n]).sum())
        self._error = 0.0

    def update(self, cell: int | tuple[int, int], reading: int, agent: int = 0) -> float:
        """Apply reading ``reading`` (0/1) of agent ``agent``'s sensor at ``cell``.

        Returns the step's log normaliser ``log P(e_t | e_1:t-1)``.
        """
        if reading not in (0, 1, True, False):
            raise ValueError(f"a binary reading is 0 or 1, got {reading!r}")
        if not 0 <= agent < len(self._sensors):
            raise ValueError(f"agent {agent} out of range 0..{len(self._sensors) - 1}")
        fpr, fnr, match = self._sensors[agent]
        index = self.grid.index(cell)
        assert self.model.layout is not None
        self._known[self.model.layout.locations[agent]] = index
        return self.apply(match[index], int(reading), fpr, fnr)

    def step(self, controls: Mapping[str, int | str],
             evidence: Mapping[str, int | str] | None = None) -> float:
        """Advance one slice with the given controls and readings (the static target does not
        move, so only the readings change the belief); returns the log normaliser."""
        lowered, layout = self._lowered, self.model.layout
        assert layout is not None
        now = lowered.advance_known(self._known, lowered.controls_index(controls))
        values = lowered.evidence_index(evidence or {})
        before = self.log_evidence
        for agent, (location, name) in enumerate(zip(layout.locations, layout.readings)):
            if name in values:
                fpr, fnr, match = self._sensors[agent]
                self.apply(match[now[location]], values[name], fpr, fnr)
        self._known = now
        return self.log_evidence - before

    def apply(self, state: int, reading: int, fpr: float, fnr: float) -> float:
        """Apply a reading at target state ``state`` with the given sensor rates (O(1))."""
        hit, miss = (1.0 - fnr, fpr) if reading else (fnr, 1.0 - fpr)
        before = self.log_evidence
        if hit == 0.0 or miss == 0.0:
            self._dense_update(state, hit, miss)
        else:
            # Scalar maths with ``math``: numpy's scalar calls cost more than the update itself.
            old = float(self._w[state])
            new = old + (math.log(hit) - math.log(miss))
            self._offset += math.log(miss)
            self._w[state] = new
            removed, added = math.exp(old) if old > -math.inf else 0.0, math.exp(new) if new > -math.inf else 0.0
            total = self._total - removed + added
            if total < TINY_TOTAL or not np.isfinite(total):  # zero, or too small to keep digits
                self._recompute(rebase=True)
            else:
                # Absolute rounding error accrued since the last exact total: each operation
                # errs by at most EPS times the magnitudes involved, and absolute errors add.
                # It is weighed against the total *now*: a later cancellation (a towering
                # cell sinking back) exposes errors made while the total was large.
                self._error += EPS * (self._total + removed + added)
                self._total = total
                if self._error > RECOMPUTE_TOLERANCE * total or new > REBASE_GAP:
                    self._recompute(rebase=new > REBASE_GAP)
                    self.recomputations += 1
        self.readings += 1
        after = self.log_evidence
        if after == -np.inf:
            raise ValueError(f"reading {reading} at state {state} has zero probability under the model")
        return after - before

    def _dense_update(self, state: int, hit: float, miss: float) -> None:
        """A reading with a zero rate (fpr or fnr of 0 or 1): O(n), exact."""
        log_hit, log_miss = _log(hit), _log(miss)
        change = np.full_like(self._w, log_miss)
        change[state] = log_hit
        weights = self._w + change
        if not np.isfinite(np.max(weights)):
            # Checked before anything changes: the filter stays as it was.
            raise ValueError(f"reading at state {state} has zero probability under the model")
        self._w = weights
        self._recompute(rebase=True)

    def exclude(self, state: int) -> None:
        """Condition on "no target at ``state``" (the sequential multi-target search): O(n)."""
        self._w[state] = -np.inf
        self._recompute(rebase=True)

    # ---- read-outs ----------------------------------------------------------------------

    @property
    def steps(self) -> int:
        """Readings applied so far (one per :meth:`update`)."""
        return self.readings

    @property
    def known(self) -> dict[str, int]:
        """The agents' positions (and any other variable known from the controls)."""
        return {n: int(v) for n, v in self._known.items() if n in self._lowered.known}

    def marginal(self, name: str) -> np.ndarray:
        """Filtered marginal of a hidden variable: the target's belief, one-hot for a known one."""
        if name in self._lowered.known:
            return np.eye(self._lowered.cards[name])[self._known[name]]
        if name != self._lowered.tracked[0]:
            raise ValueError(f"{name!r} is not a hidden variable of model {self.model.name!r}")
        return self.belief

    def predicted_belief(self) -> np.ndarray:
        """The belief one step ahead: the target is static, so :attr:`belief`."""
        return self.belief

    def log_joints(self) -> tuple[float, float]:
        """``(log_joint_present, log_joint_absent)``: what the SPRT reads."""
        return self.log_joint_present, self.log_joint_absent

    @property
    def log_joint_present(self) -> float:
        return self._offset + _log(self._total)

    @property
    def log_joint_absent(self) -> float:
        return self._offset + float(self._w[self.n])

    @property
    def log_evidence(self) -> float:
        """``log P(e_1:t)``."""
        present, absent = self.log_joint_present, self.log_joint_absent
        top = max(present, absent)
        if top == -math.inf:
            return -math.inf
        return top + math.log(math.exp(present - top) + math.exp(absent - top))

    @property
    def p_present(self) -> float:
        """``P(target present | e_1:t)``."""
        present, absent = self.log_joint_present, self.log_joint_absent
        if present == -math.inf:
            return 0.0
        return 1.0 / (1.0 + math.exp(min(absent - present, 700.0)))

    @property
    def belief(self) -> np.ndarray:
        """Normalised belief, length ``n+1`` (O(n); computed exactly from the weights)."""
        weights = np.exp(self._w - np.max(self._w))
        return weights / weights.sum()

    @property
    def most_probable_cell(self) -> int:
        """The cell of highest belief (ties, within :data:`~rocsafe_dbn.inference.ties.TIE_RTOL`:
        the lowest index): one vectorised pass, O(n)."""
        weights = self._w[: self.n]
        if not (weights > -np.inf).any():
            raise ValueError("every cell has zero probability")
        return int(first_best(weights[None, :], log=True)[0])


def check_open_rates(fpr: float | np.ndarray, fnr: float | np.ndarray) -> None:
    """Raise ``ValueError`` naming the first rate pair not strictly inside (0, 1): the batched
    fast path works in log space (and the simulator's compiled kernel replays it)."""
    fpr, fnr = np.asarray(fpr, dtype=float), np.asarray(fnr, dtype=float)
    outside = (fpr <= 0) | (fpr >= 1) | (fnr <= 0) | (fnr >= 1)
    if outside.any():
        bad_fpr = np.broadcast_to(fpr, outside.shape)[outside].flat[0]
        bad_fnr = np.broadcast_to(fnr, outside.shape)[outside].flat[0]
        raise ValueError(f"the batched fast path needs rates strictly inside (0, 1), got fpr "
                         f"{float(bad_fpr)!r}, fnr {float(bad_fnr)!r}")


def reading_log_terms(fpr: float | np.ndarray,
                      fnr: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The batched fast path's log terms of one reading, indexed by the reading on the last axis.

    ``log_miss[..., v]`` is ``log P(reading = v | no target in the cell read)`` (every state
    but the cell read is multiplied by it, so it goes into the offset) and ``delta[..., v]``
    the log ratio of the cell read's factor to it: ``log((1 - fnr) / fpr)`` for a 1,
    ``log(fnr / (1 - fpr))`` for a 0. Rates are scalars or arrays (one per row).
    """
    fpr, fnr = np.asarray(fpr, dtype=float), np.asarray(fnr, dtype=float)
    log_miss = np.stack([np.log1p(-fpr), np.log(fpr)], axis=-1)
    delta = np.stack([np.log(fnr), np.log1p(-fnr)], axis=-1) - log_miss
    return log_miss, delta


class BatchStaticTargetFilter:
    """Many independent static-target grid beliefs advanced at once (one per Monte Carlo run).

    All per-run read-outs are ``(R,)`` arrays; :meth:`belief` is ``(R, n+1)``.

    Parameters
    ----------
    prior:
        ``(R, n+1)`` array of priors (rows may differ, e.g. a Gaussian centred per run).
    """

    def __init__(self, prior: np.ndarray) -> None:
        prior = np.asarray(prior, dtype=float)
        if prior.ndim != 2 or prior.shape[1] < 2:
            raise ValueError(f"prior must be an (R, n+1) array, got shape {prior.shape}")
        bad = (prior < 0).any(axis=1) | ~np.isclose(prior.sum(axis=1), 1.0, rtol=0, atol=1e-9)
        if bad.any():
            row = int(np.argmax(bad))
            raise ValueError(f"prior row {row} is not a probability vector (>= 0, summing to 1 "
                             f"within 1e-9): it sums to {prior[row].sum()!r}, minimum {prior[row].min()!r}")
        self.runs, width = prior.shape
        self.n = width - 1
        self._model: TwoTBN | None = None
        self._sensors: list[BinarySensorCPD] = []
        self._known: dict[str, np.ndarray] = {}
        with np.errstate(divide="ignore"):
            self._w = np.log(prior)
        self._offset = np.zeros(self.runs)
        self._total = np.zeros(self.runs)
        self._error = np.zeros(self.runs)
        self._recompute(slice(None))
        present, absent = self.log_joints()
        self.prior_log_odds = present - absent

    @classmethod
    def from_model(cls, model: TwoTBN, runs: int,
                   initial: Mapping[str, ArrayLike] | None = None) -> BatchStaticTargetFilter:
        """``runs`` beliefs of ``model`` (which must fit the fast path) that can also
        :meth:`step` with the model's controls and readings; ``initial`` overrides the slice-0
        states of known variables (a drone's start cell), one per run or one for all."""
        lowered, sensors = static_target_sensors(model)
        filt = cls(np.broadcast_to(lowered.prior(), (runs, lowered.shape[0])))
        filt._model = model
        filt._sensors = sensors
        known = {n: np.full(runs, v, dtype=np.int64) for n, v in lowered.initial_known().items()}
        for name, value in (initial or {}).items():
            if name not in known:
                raise ValueError(f"initial state given for {name!r}, which is not a known "
                                 f"variable of model {model.name!r}; known: {sorted(known)}")
            known[name] = np.broadcast_to(np.asarray(value, dtype=np.int64), (runs,)).copy()
        filt._known = known
        return filt

    def step(self, rows: ArrayLike, controls: Mapping[str, ArrayLike],
             evidence: Mapping[str, ArrayLike]) -> np.ndarray:
        """Advance runs ``rows`` one slice with per-run controls and readings (a filter made by
        :meth:`from_model`); the static target does not move, so only the readings count.
        Returns the ``(m,)`` log normalisers."""
        model = self._model
        if model is None or model.layout is None:
            raise ValueError("this BatchStaticTargetFilter was built from priors and knows no model: "
                             "use update(rows, cells, readings, fpr, fnr), or build it with "
                             "BatchStaticTargetFilter.from_model")
        rows = np.asarray(rows, dtype=np.int64)
        m = len(rows)
        missing = set(model.names(Role.CONTROL)) - set(controls)
        if missing:
            raise ValueError(f"no value given for the control variable(s) {sorted(missing)}")
        unknown = set(evidence) - set(model.layout.readings)
        if unknown:
            raise ValueError(f"{sorted(unknown)} are not readings of model {model.name!r}; "
                             f"readings: {list(model.layout.readings)}")
        now = {n: np.broadcast_to(np.asarray(v, dtype=np.int64), (m,)) for n, v in controls.items()}
        previous_known = {n: v[rows] for n, v in self._known.items()}
        for name in model.slice_order("transition"):
            if name in self._known:
                cpd = model.transition_cpd(name)
                parents = [previous_known[b] if lag else now[b]
                           for b, lag in (split_reference(p) for p in cpd.parents)]
                now[name] = cpd.sample(parents, m, np.random.default_rng(0))  # deterministic
        before = self._log_evidence_of(rows)
        for sensor, location, reading in zip(self._sensors, model.layout.locations,
                                             model.layout.readings):
            if reading in evidence:
                cells = np.asarray(sensor.match, dtype=np.int64)[now[location]]
                values = np.broadcast_to(np.asarray(evidence[reading], dtype=np.int64), (m,))
                self._apply(rows, cells, values, sensor.fpr, sensor.fnr)
        for name in self._known:
            self._known[name][rows] = now[name]
        return self._log_evidence_of(rows) - before

    def _recompute(self, rows: np.ndarray | slice) -> None:
        # A slice (all rows, at construction) indexes views instead of copying rows.
        if isinstance(rows, np.ndarray) and rows.size == 0:
            return
        cells = self._w[rows, : self.n]
        top = cells.max(axis=1)
        top = np.where(np.isfinite(top), top, 0.0)
        self._w[rows] -= top[:, None]
        self._offset[rows] += top
        self._total[rows] = np.exp(self._w[rows, : self.n]).sum(axis=1)
        self._error[rows] = 0.0

    def update(self, rows: ArrayLike, states: ArrayLike, readings: ArrayLike,
               fpr: float | np.ndarray, fnr: float | np.ndarray) -> np.ndarray:
        """Apply one reading to each of the runs ``rows`` (distinct), O(len(rows)).

        ``states`` are target-state indices (cells), ``readings`` 0/1, rates scalars or per row.
        Rates must lie strictly inside (0, 1). Returns the ``(m,)`` log normalisers.
        """
        rows = np.asarray(rows, dtype=np.int64)
        before = self._log_evidence_of(rows)
        self._apply(rows, np.asarray(states, dtype=np.int64), readings, fpr, fnr)
        return self._log_evidence_of(rows) - before

    def _log_evidence_of(self, rows: np.ndarray) -> np.ndarray:
        return np.logaddexp(*self.log_joints(rows))

    def _apply(self, rows: np.ndarray, states: np.ndarray, readings: ArrayLike,
               fpr: float | np.ndarray, fnr: float | np.ndarray) -> None:
        readings = np.asarray(readings, dtype=bool)
        fpr, fnr = np.asarray(fpr, dtype=float), np.asarray(fnr, dtype=float)
        check_open_rates(fpr, fnr)
        log_misses, deltas = reading_log_terms(fpr, fnr)  # (..., 2): reading 0, reading 1
        log_miss = np.where(readings, log_misses[..., 1], log_misses[..., 0])
        delta = np.where(readings, deltas[..., 1], deltas[..., 0])
        flat = rows * (self.n + 1) + np.asarray(states, dtype=np.int64)
        weights = self._w.reshape(-1)  # a view: the array is C-contiguous
        old = weights[flat]
        new = old + delta
        self._offset[rows] += log_miss
        weights[flat] = new
        removed, added = np.exp(old), np.exp(new)
        before = self._total[rows]
        total = before - removed + added
        bad = ~(total > 0) | ~np.isfinite(total)
        safe_total = np.where(bad, 1.0, total)
        # Absolute error against the current total, as in StaticTargetFilter.apply.
        self._error[rows] += EPS * (before + removed + added)
        self._total[rows] = safe_total
        needs = (bad | (safe_total < TINY_TOTAL)
                 | (self._error[rows] > RECOMPUTE_TOLERANCE * safe_total) | (new > REBASE_GAP))
        self._recompute(rows[needs])

    def state_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The filter's own state ``(log_weights (R, n+1), offset, total, error)`` (each
        ``(R,)``), for a compiled loop that replays :meth:`update` and :meth:`exclude` in place
        (the simulator's compiled kernel). Anything else should use the methods."""
        return self._w, self._offset, self._total, self._error

    def exclude(self, rows: ArrayLike, states: ArrayLike) -> None:
        """Condition runs ``rows`` on "no target at ``states``" (O(n) per row)."""
        rows = np.asarray(rows, dtype=np.int64)
        self._w[rows, np.asarray(states, dtype=np.int64)] = -np.inf
        self._recompute(rows)

    def _rows(self, rows: ArrayLike | None) -> np.ndarray | slice:
        return slice(None) if rows is None else np.asarray(rows, dtype=np.int64)

    def log_joints(self, rows: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(log P(e, present), log P(e, absent))`` of runs ``rows`` (all by default), the
        SPRT's inputs."""
        picked = self._rows(rows)
        offset = self._offset[picked]
        with np.errstate(divide="ignore"):
            return offset + np.log(self._total[picked]), offset + self._w[picked, self.n]

    @property
    def log_joint_present(self) -> np.ndarray:
        """Deprecated: ``log_joints()[0]`` (the batched filters' one spelling)."""
        warnings.warn("BatchStaticTargetFilter.log_joint_present is deprecated; use log_joints()[0]",
                      DeprecationWarning, stacklevel=2)
        return self.log_joints()[0]

    @property
    def log_joint_absent(self) -> np.ndarray:
        """Deprecated: ``log_joints()[1]``."""
        warnings.warn("BatchStaticTargetFilter.log_joint_absent is deprecated; use log_joints()[1]",
                      DeprecationWarning, stacklevel=2)
        return self.log_joints()[1]

    @property
    def log_evidence(self) -> np.ndarray:
        """``(R,)`` ``log P(e_1:t)`` per run."""
        return np.logaddexp(*self.log_joints())

    def p_present(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m,)`` posterior probability of presence (a method: it was a property
        before this release)."""
        picked = self._rows(rows)
        # In log space: after rebasing the absent weight can exceed exp's range.
        with np.errstate(divide="ignore", over="ignore"):
            return 1.0 / (1.0 + np.exp(self._w[picked, self.n] - np.log(self._total[picked])))

    def predicted_belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        """The beliefs one step ahead: the target is static, so :meth:`belief`."""
        return self.belief(rows)

    def most_probable_cells(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m,)`` the cell of highest belief per run (ties, within
        :data:`~rocsafe_dbn.inference.ties.TIE_RTOL`: the lowest index)."""
        return first_best(self.log_weights(rows)[:, : self.n], log=True)

    def known(self, rows: ArrayLike | None = None) -> dict[str, np.ndarray]:
        """The agents' positions (and other known variables) of a filter made by
        :meth:`from_model`; nothing for one built from priors (its callers hold them)."""
        picked = self._rows(rows)
        return {n: v[picked].copy() for n, v in self._known.items()}

    def belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        """Normalised beliefs of ``rows`` (all runs by default), shape ``(len(rows), n+1)``."""
        # The cells' weights stay within REBASE_GAP of 0 (rebased at recomputation), so the
        # running totals normalise without another pass over the cells. The absent weight is
        # not rebased and grows without bound when no target is found: shift by it when it
        # is positive so that exp cannot overflow (inf / inf).
        rows = np.arange(self.runs) if rows is None else np.asarray(rows)
        w = self._w[rows]
        shift = np.maximum(w[:, self.n], 0.0)
        weights = np.exp(w - shift[:, None])
        norm = self._total[rows] * np.exp(-shift) + weights[:, self.n]
        weights /= norm[:, None]
        return weights

    def log_weights(self, rows: ArrayLike | None = None) -> np.ndarray:
        """Unnormalised log-weights (``log P(e, X=i)`` up to a per-row constant)."""
        return (self._w if rows is None else self._w[rows]).copy()
