"""Particle filtering of any declared 2-TBN, batched over independent runs.

A particle is one joint state of the hidden variables of the current slice. Each step

1. propagates every particle by drawing each hidden variable from its own transition CPD,
   given the particle's previous slice and the controls (each CPD's ``sample``, the same draws
   that :class:`~rocsafe_dbn.inference.ForwardSampler` makes of the simulator's truth: the
   bootstrap proposal);
2. weights it by the likelihood of the evidence, ``w_i <- w_i * P(e_t | x_t^i, u_t)``;
3. adds ``log sum_i W_{i} P(e_t | x_t^i)`` (``W`` the normalised weights before the step) to the
   log-evidence estimate, whose exponential is an unbiased estimate of ``P(e_1:t | u_1:t)``;
4. resamples when the effective sample size ``1 / sum_i W_i^2`` falls below
   ``ess_threshold * N``.

Exact conditioning where the structure allows it (Rao-Blackwellisation):

- a hidden variable that is deterministic given its parents (the search model's ``AgentLoc`` and
  ``SearchStatus`` given the actions) is propagated by its rule: every particle carries the same,
  exact value and no variate is drawn;
- a *static* hidden variable (``StaticCPD``) whose B0 reads only other such variables and which no
  non-evidence CPD reads (the static ``TargetLoc``) is not sampled at all: each particle carries
  its exact conditional belief over these variables, updated by Bayes' rule, and its weight is the
  predictive likelihood ``sum_x b_i(x) P(e_t | x, x_t^i)``. When nothing else is random, every
  particle is the same and the filter keeps one: it is then the exact filter.

Everything else (a moving target, a hidden own position, a battery level) is sampled.

Axis conventions: runs ``R`` on axis 0, particles ``N`` on axis 1. Sampled variables are
``(R, N)`` int64 arrays; the conditioned belief is ``(R, N, *exact_shape)`` over
:attr:`BatchParticleFilter.exact` in that order; log weights are ``(R, N)``, normalised per run.

This is the toolkit's own code (a bootstrap filter with Rao-Blackwellised static variables, as in
Doucet, de Freitas, Murphy and Russell, 2000), written against the declared CPDs' ``sample`` and
tables.
"""

from __future__ import annotations

import enum
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from rocsafe_dbn.inference.exact import search_inputs
from rocsafe_dbn.inference.lowering import LoweredModel
from rocsafe_dbn.inference.ties import first_best
from rocsafe_dbn.models.cpds import CPD, BinarySensorCPD, StaticCPD, TransitionCPD
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import Role, split_reference

#: Most floats the conditioned beliefs of one filter may hold (runs x particles x states): 1 GiB.
MAX_CONDITIONED_ENTRIES = 2**27


class Resampling(enum.Enum):
    """How ancestors are drawn when the effective sample size is low.

    All three are unbiased (each particle's expected number of offspring is ``N W_i``); systematic
    and stratified have lower variance than multinomial.
    """

    SYSTEMATIC = "systematic"  # one uniform per run: u_k = (u + k) / N
    STRATIFIED = "stratified"  # one uniform per offspring: u_k = (u_k' + k) / N
    MULTINOMIAL = "multinomial"  # N independent uniforms per run


def _logsumexp(values: np.ndarray, axis: int) -> np.ndarray:
    top = np.max(values, axis=axis, keepdims=True)
    safe = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(np.exp(values - safe).sum(axis=axis, keepdims=True)) + safe
    return np.squeeze(out, axis=axis)


def conditioned_variables(model: TwoTBN, fixed: Sequence[str] = ()) -> tuple[str, ...]:
    """The hidden variables a particle filter can condition on exactly instead of sampling.

    The greatest set of static hidden variables (``StaticCPD`` transitions) whose B0 CPDs read
    only members, that no non-evidence CPD outside the set reads, and that are not given a
    fixed slice-0 state (``fixed``). Their conditional joint given a particle's sampled
    variables changes only through the evidence.
    """
    candidates = {n for n in model.names(Role.HIDDEN)
                  if isinstance(model.transition_cpd(n), StaticCPD) and n not in fixed}
    evidence = set(model.names(Role.EVIDENCE))
    changed = True
    while changed:
        changed = False
        for name in sorted(candidates):
            readers = [c for c in (*model.initial, *model.transition)
                       if c.variable not in candidates and c.variable not in evidence
                       and any(split_reference(p)[0] == name for p in c.parents)]
            own = [split_reference(p)[0] for p in model.initial_cpd(name).parents]
            if readers or any(p not in candidates for p in own):
                candidates.discard(name)
                changed = True
    return tuple(n for n in model.names(Role.HIDDEN) if n in candidates)


class BatchParticleFilter:
    """``R`` particle filters of one declared model, ``N`` particles each.

    Parameters
    ----------
    model:
        Any declared :class:`TwoTBN`.
    runs:
        Number of independent runs ``R``.
    n_particles:
        Particles per run ``N``.
    rng:
        The only source of randomness (propagation and resampling).
    resample:
        The resampling scheme (a :class:`Resampling` or its value).
    ess_threshold:
        Resample a run when its effective sample size is below ``ess_threshold * N``; ``1``
        resamples every step, ``0`` never.
    initial:
        Slice-0 states overriding B0, one per run or one for all (a drone's start cell).
    prior:
        Optional ``(R, card)`` prior over the (single) hypothesis variable replacing its B0.
    rao_blackwellise:
        Condition exactly on the variables of :func:`conditioned_variables`; ``False`` samples
        every hidden variable (for checking the two against each other).

    Examples
    --------
    >>> from rocsafe_dbn.models import RandomWalk, search_model
    >>> model = search_model(3, 3, fpr=0.2, fnr=0.15, motion=RandomWalk(0.8))
    >>> f = BatchParticleFilter(model, runs=2, n_particles=20000, rng=np.random.default_rng(0))
    >>> _ = f.step([0, 1], {"Action": [4, 4]}, {"SensorReading": [1, 0]})
    >>> f.p_present([0, 1]).round(2).tolist()  # exact: 0.5807, 0.4747
    [0.58, 0.47]
    """

    def __init__(self, model: TwoTBN, runs: int, n_particles: int, rng: np.random.Generator,
                 resample: Resampling | str = Resampling.SYSTEMATIC, ess_threshold: float = 0.5,
                 initial: Mapping[str, ArrayLike] | None = None, prior: np.ndarray | None = None,
                 rao_blackwellise: bool = True) -> None:
        if isinstance(n_particles, bool) or not isinstance(n_particles, (int, np.integer)) \
                or n_particles < 1:
            raise ValueError(f"n_particles must be a positive integer, got {n_particles!r}")
        if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
            raise ValueError(f"runs must be a positive integer, got {runs!r}")
        if not 0.0 <= float(ess_threshold) <= 1.0:
            raise ValueError(f"ess_threshold must lie in [0, 1], got {ess_threshold!r}")
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        try:
            self.resampling = Resampling(resample)
        except ValueError:
            raise ValueError(f"resample must be one of {[r.value for r in Resampling]}, "
                             f"got {resample!r}") from None
        self.model = model
        self.runs = int(runs)
        self.n_particles = int(n_particles)
        self.rng = rng
        self.ess_threshold = float(ess_threshold)
        self.cards = model.cardinalities
        overrides = {name: np.broadcast_to(np.asarray(v, dtype=np.int64), (self.runs,)).copy()
                     for name, v in (initial or {}).items()}
        # The lowered model only validates names and finds the known variables.
        self.lowered = LoweredModel(model, {n: int(v[0]) for n, v in overrides.items()})
        self.exact = conditioned_variables(model, tuple(overrides)) if rao_blackwellise else ()
        self.sampled = tuple(n for n in model.names(Role.HIDDEN) if n not in self.exact)
        self.exact_shape = tuple(self.cards[n] for n in self.exact)
        self._exact_axis = {n: i for i, n in enumerate(self.exact)}
        self._initial_order = [model.initial_cpd(n) for n in model.slice_order("initial")
                               if n not in self.exact]
        self._transition_order = [model.transition_cpd(n) for n in model.slice_order("transition")
                                  if n in self.sampled]
        # With nothing random left to sample, all particles coincide: keep one (exact filtering).
        stochastic = [c for c in (*self._initial_order, *self._transition_order)
                      if not c.deterministic and c.variable not in overrides
                      and not (c in self._initial_order and getattr(c, "point_mass", None) is not None)]
        self.width = self.n_particles if stochastic or (prior is not None and self._target_sampled()) \
            else 1
        size = self.runs * self.width * int(np.prod(self.exact_shape, dtype=np.int64))
        if self.exact and size > MAX_CONDITIONED_ENTRIES:
            raise ValueError(
                f"the exactly conditioned beliefs over {list(self.exact)} need {size} floats "
                f"({self.runs} runs x {self.width} particles x {int(np.prod(self.exact_shape))} "
                f"states), more than {MAX_CONDITIONED_ENTRIES}: use fewer runs or particles, or "
                "rao_blackwellise=False")
        self._tables: dict[int, np.ndarray] = {}
        self._absent_value = model.hypothesis.absent if model.hypothesis is not None else -1
        self.particles = self._initial_particles(overrides, prior)
        self.conditioned = self._initial_conditioned(prior)
        self.log_weights = np.full((self.runs, self.width), -np.log(self.width))
        self.log_evidence = np.zeros(self.runs)
        self.resampled = np.zeros(self.runs, dtype=np.int64)  # resampling events per run
        self.prior_log_odds = (self._log_odds(np.arange(self.runs)) if model.hypothesis
                               else np.full(self.runs, np.nan))

    @property
    def compiled(self) -> LoweredModel:
        """Deprecated: :attr:`lowered` (the model lowered to arrays)."""
        warnings.warn(f"{type(self).__name__}.compiled is deprecated; use .lowered",
                      DeprecationWarning, stacklevel=2)
        return self.lowered

    def _target_sampled(self) -> bool:
        hypothesis = self.model.hypothesis
        return hypothesis is not None and hypothesis.variables[0] in self.sampled

    # ---- slice 0 ------------------------------------------------------------------------

    def _initial_particles(self, overrides: Mapping[str, np.ndarray],
                           prior: np.ndarray | None) -> dict[str, np.ndarray]:
        R, N = self.runs, self.width
        state: dict[str, np.ndarray] = {}
        target = self.model.hypothesis.variables[0] if self.model.hypothesis else None
        for cpd in self._initial_order:
            name = cpd.variable
            if name in overrides:
                state[name] = np.repeat(overrides[name], N)
            elif prior is not None and name == target:
                state[name] = self._draw_rows(self._check_prior(prior), R * N)
            else:
                state[name] = cpd.sample([state[p] for p in cpd.parents], R * N, self.rng)
        return {n: v.reshape(R, N) for n, v in state.items()}

    def _check_prior(self, prior: np.ndarray) -> np.ndarray:
        hypothesis = self.model.hypothesis
        if hypothesis is None or len(hypothesis.variables) != 1:
            raise ValueError("a prior replaces the B0 of a single hypothesis variable; the model "
                             f"{self.model.name!r} has none")
        card = self.cards[hypothesis.variables[0]]
        prior = np.asarray(prior, dtype=float)
        if prior.shape != (self.runs, card):
            raise ValueError(f"prior must have shape ({self.runs}, {card}), got {prior.shape}")
        if (prior < 0).any() or np.abs(prior.sum(axis=1) - 1.0).max() > 1e-9:
            raise ValueError("each row of the prior must be a probability vector")
        return prior

    def _draw_rows(self, prior: np.ndarray, size: int) -> np.ndarray:
        """One state per particle from its run's row of ``prior`` (inverse CDF)."""
        cumulative = np.cumsum(np.repeat(prior, self.width, axis=0), axis=1)
        u = self.rng.random(size)
        return np.minimum((cumulative <= u[:, None]).sum(axis=1), prior.shape[1] - 1)

    def _initial_conditioned(self, prior: np.ndarray | None) -> np.ndarray | None:
        if not self.exact:
            return None
        joint = np.ones(self.exact_shape)
        for name in self.exact:
            cpd = self.model.initial_cpd(name)
            table = self._table(cpd)
            joint = joint * self._place(table, [name, *cpd.parents], lead=0)
        joint = joint / joint.sum()
        conditioned = np.broadcast_to(joint, (self.runs, self.width, *self.exact_shape)).copy()
        target = self.model.hypothesis.variables[0] if self.model.hypothesis else None
        if prior is not None and target in self._exact_axis:
            prior = self._check_prior(prior)
            marginal = self._exact_marginal(conditioned, target)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(marginal > 0, prior[:, None, :] / marginal, 0.0)
            if (prior[:, None, :][marginal == 0] > 0).any():
                raise ValueError("the prior puts mass on target states the model rules out")
            conditioned = conditioned * self._along(ratio, target)
            conditioned /= self._sum_exact(conditioned)[(..., *([None] * len(self.exact)))]
        return conditioned

    # ---- helpers ------------------------------------------------------------------------

    def _table(self, cpd: CPD) -> np.ndarray:
        table = self._tables.get(id(cpd))
        if table is None:
            cards = {cpd.variable: self.cards[cpd.variable]}
            cards.update({p: self.cards[split_reference(p)[0]] for p in cpd.parents})
            table = np.asarray(cpd.table(cards))
            self._tables[id(cpd)] = table
        return table

    def _place(self, factor: np.ndarray, names: Sequence[str], lead: int) -> np.ndarray:
        """``factor`` (``lead`` leading axes, then one per name in ``names``, all conditioned
        variables) reshaped to broadcast against ``(*lead axes, *exact_shape)``."""
        bases = [split_reference(n)[0] for n in names]
        axes = [self._exact_axis[b] for b in bases]
        order = list(range(lead)) + [lead + i for i in np.argsort(axes)]
        moved = np.transpose(factor, order)
        shape = list(factor.shape[:lead]) + [1] * len(self.exact)
        for i in np.argsort(axes):
            shape[lead + axes[i]] = factor.shape[lead + i]
        return moved.reshape(shape)

    def _along(self, values: np.ndarray, name: str) -> np.ndarray:
        """``(..., card)`` values along conditioned variable ``name`` of ``(..., *exact_shape)``."""
        shape = list(values.shape[:-1]) + [1] * len(self.exact)
        shape[values.ndim - 1 + self._exact_axis[name]] = values.shape[-1]
        return values.reshape(shape)

    def _sum_exact(self, conditioned: np.ndarray) -> np.ndarray:
        k = len(self.exact)
        return conditioned.sum(axis=tuple(range(conditioned.ndim - k, conditioned.ndim)))

    def _exact_marginal(self, conditioned: np.ndarray, name: str) -> np.ndarray:
        k = len(self.exact)
        lead = conditioned.ndim - k
        axes = tuple(lead + i for i in range(k) if i != self._exact_axis[name])
        return conditioned.sum(axis=axes) if axes else conditioned

    def _probability(self, cpd: CPD, value: np.ndarray, parents: Sequence[np.ndarray]) -> np.ndarray:
        """``P(variable = value | parents)`` per row."""
        p_one = getattr(cpd, "p_one", None)  # binary detectors give it without a dense table
        if p_one is not None:
            p = p_one(parents)
            return np.where(value == 1, p, 1.0 - p)
        return self._table(cpd)[(value, *parents)]

    # ---- filtering ----------------------------------------------------------------------

    def _expand(self, values: ArrayLike, m: int) -> np.ndarray:
        """A per-run value (or one for all) repeated for each particle: ``(m * width,)``."""
        return np.repeat(np.broadcast_to(np.asarray(values, dtype=np.int64), (m,)), self.width)

    def step(self, rows: ArrayLike, controls: Mapping[str, ArrayLike],
             evidence: Mapping[str, ArrayLike]) -> np.ndarray:
        """Advance runs ``rows`` one slice with per-run controls and (possibly partial) evidence.

        Returns the ``(m,)`` estimated log normalisers ``log P(e_t | e_1:t-1, u_1:t)``.
        """
        rows = np.asarray(rows, dtype=np.int64)
        m, N = len(rows), self.width
        missing = set(self.lowered.controls) - set(controls)
        if missing:
            raise ValueError(f"no value given for the control variable(s) {sorted(missing)}")
        unknown = set(evidence) - set(self.lowered.evidence)
        if unknown:
            raise ValueError(f"{sorted(unknown)} are not evidence variables; evidence: "
                             f"{list(self.lowered.evidence)}")
        previous = {n: v[rows].ravel() for n, v in self.particles.items()}
        now = {n: self._expand(v, m) for n, v in controls.items()}
        for cpd in self._transition_order:
            parents = [previous[b] if lag else now[b]
                       for b, lag in (split_reference(p) for p in cpd.parents)]
            now[cpd.variable] = cpd.sample(parents, m * N, self.rng)
        log_likelihood = np.zeros(m * N)
        conditioned = self.conditioned[rows].reshape(m * N, *self.exact_shape) \
            if self.conditioned is not None else None
        for name, value in evidence.items():
            cpd = self.model.transition_cpd(name)
            observed = self._expand(value, m)
            factor = self._factor(cpd, observed, now)
            if factor.ndim == 1:
                with np.errstate(divide="ignore"):
                    log_likelihood += np.log(factor)
            else:
                assert conditioned is not None
                conditioned = conditioned * factor
        if conditioned is not None:
            mass = self._sum_exact(conditioned)
            with np.errstate(divide="ignore", invalid="ignore"):
                log_likelihood += np.log(mass)
                conditioned = conditioned / np.where(mass > 0, mass, 1.0)[
                    (..., *([None] * len(self.exact)))]
            assert self.conditioned is not None
            self.conditioned[rows] = conditioned.reshape(m, N, *self.exact_shape)
        for name in self.sampled:
            self.particles[name][rows] = now[name].reshape(m, N)
        increment = self._reweight(rows, log_likelihood.reshape(m, N), "the evidence")
        self._maybe_resample(rows)
        return increment

    def _factor(self, cpd: CPD, value: np.ndarray, now: Mapping[str, np.ndarray],
                location: np.ndarray | None = None) -> np.ndarray:
        """``P(e | particle)`` per particle row, ``(M,)``, or ``(M, *exact_shape)`` over the
        conditioned variables when the CPD reads any of them."""
        bases = [split_reference(p)[0] for p in cpd.parents]
        if location is not None:
            now = {**now, bases[0]: location}
        if not any(b in self._exact_axis for b in bases):
            return self._probability(cpd, value, [now[b] for b in bases])
        M = len(value)
        if isinstance(cpd, BinarySensorCPD):
            cell = np.asarray(cpd.match, dtype=np.int64)[now[bases[0]]]
            hit = np.zeros((M,) + (1,) * len(self.exact), dtype=bool)
            for target in bases[1:]:
                if target in self._exact_axis:
                    states = np.arange(self.cards[target])[None, :] == cell[:, None]
                    hit = hit | self._along(states, target)
                else:
                    hit = hit | (now[target] == cell).reshape((M,) + (1,) * len(self.exact))
            one = (value == 1).reshape((M,) + (1,) * len(self.exact))
            p_one = np.where(hit, 1.0 - cpd.fnr, cpd.fpr)
            return np.where(one, p_one, 1.0 - p_one)
        # Generic: the dense table with the reading and the particles' states indexed out.
        table = self._table(cpd)
        inside = [i for i, b in enumerate(bases) if b in self._exact_axis]
        outside = [i for i, b in enumerate(bases) if b not in self._exact_axis]
        moved = np.transpose(table, [0, *(1 + i for i in outside), *(1 + i for i in inside)])
        factor = moved[(value, *(now[bases[i]] for i in outside))]
        return self._place(factor, [bases[i] for i in inside], lead=1)

    def _reweight(self, rows: np.ndarray, log_likelihood: np.ndarray, what: str) -> np.ndarray:
        weighted = self.log_weights[rows] + log_likelihood
        increment = _logsumexp(weighted, axis=1)
        if not np.isfinite(increment).all():
            bad = int(rows[np.argmin(np.isfinite(increment))])
            raise ValueError(f"{what} of run {bad} has zero probability under every particle "
                             f"({self.n_particles} particles): use more particles")
        self.log_weights[rows] = weighted - increment[:, None]
        self.log_evidence[rows] += increment
        return increment

    # ---- resampling ---------------------------------------------------------------------

    def ess(self, rows: ArrayLike) -> np.ndarray:
        """``(m,)`` effective sample sizes ``1 / sum_i W_i^2``."""
        weights = np.exp(self.log_weights[np.asarray(rows, dtype=np.int64)])
        return 1.0 / (weights**2).sum(axis=1)

    def _maybe_resample(self, rows: np.ndarray) -> None:
        if self.width == 1:
            return
        low = rows[self.ess(rows) < self.ess_threshold * self.width]
        if len(low):
            self.resample(low)

    def resample(self, rows: ArrayLike) -> None:
        """Draw ``N`` ancestors per run in ``rows`` by their weights; the weights become equal."""
        rows = np.asarray(rows, dtype=np.int64)
        k, N = len(rows), self.width
        if k == 0:
            return
        cumulative = np.cumsum(np.exp(self.log_weights[rows]), axis=1)
        cumulative /= cumulative[:, -1:]
        offsets = np.arange(N)[None, :]
        if self.resampling is Resampling.SYSTEMATIC:
            u = (self.rng.random((k, 1)) + offsets) / N
        elif self.resampling is Resampling.STRATIFIED:
            u = (self.rng.random((k, N)) + offsets) / N
        else:
            u = self.rng.random((k, N))
        # One sorted search for all runs: run j's cumulative weights are shifted by j.
        shift = np.arange(k)[:, None]
        flat = np.searchsorted((cumulative + shift).ravel(), (u + shift).ravel(), side="right")
        ancestors = np.clip(flat.reshape(k, N) - shift * N, 0, N - 1)
        picked = (rows[:, None], ancestors)
        for name in self.particles:
            self.particles[name][rows] = self.particles[name][picked]
        if self.conditioned is not None:
            self.conditioned[rows] = self.conditioned[picked]
        self.log_weights[rows] = -np.log(N)
        self.resampled[rows] += 1

    # ---- beliefs ------------------------------------------------------------------------

    def _rows(self, rows: ArrayLike | None) -> np.ndarray:
        return np.arange(self.runs) if rows is None else np.asarray(rows, dtype=np.int64)

    def weights(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m, width)`` normalised particle weights."""
        return np.exp(self.log_weights[self._rows(rows)])

    def marginal(self, name: str, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m, card)`` filtered marginal of a hidden variable, each row summing to 1 (and no
        entry above 1) to the last bit."""
        rows = self._rows(rows)
        weights = self.weights(rows)
        card = self.cards.get(name, 0)
        if name in self._exact_axis:
            assert self.conditioned is not None
            marginal = np.einsum("mn,mnk->mk", weights,
                                 self._exact_marginal(self.conditioned[rows], name))
        elif name not in self.particles:
            raise ValueError(f"{name!r} is not a hidden variable of model {self.model.name!r}")
        else:
            m = len(rows)
            flat = (np.arange(m)[:, None] * card + self.particles[name][rows]).ravel()
            marginal = np.bincount(flat, weights=weights.ravel(),
                                   minlength=m * card).reshape(m, card)
        # exp of normalised log weights sums to 1 only within rounding (1 + 7e-15 was seen):
        # renormalise, so that x / sum <= 1 holds exactly for every entry.
        return marginal / marginal.sum(axis=1, keepdims=True)

    def _hypothesis(self) -> tuple[str, ...]:
        if self.model.hypothesis is None:
            raise ValueError(f"model {self.model.name!r} declares no hypothesis (target present/absent)")
        return self.model.hypothesis.variables

    def _absent_per_particle(self, rows: np.ndarray) -> np.ndarray:
        """``(m, width)`` probability of "no target" given each particle."""
        variables = self._hypothesis()
        absent = self._absent_value
        p = np.ones((len(rows), self.width))
        inside = [v for v in variables if v in self._exact_axis]
        for name in variables:
            if name not in self._exact_axis:
                p = p * (self.particles[name][rows] == absent)
        if inside:
            assert self.conditioned is not None
            mask = np.ones(self.exact_shape, dtype=bool)
            for name in inside:
                mask = mask & self._along(np.arange(self.cards[name]) == absent, name)
            p = p * (self.conditioned[rows] * mask).reshape(len(rows), self.width, -1).sum(axis=2)
        return p

    def p_present(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m,)`` posterior probability that a target is present."""
        rows = self._rows(rows)
        absent = (self.weights(rows) * self._absent_per_particle(rows)).sum(axis=1)
        return np.clip(1.0 - absent, 0.0, 1.0)

    def log_joints(self, rows: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(log P(e, present), log P(e, absent))`` per run (estimates): what the SPRT reads."""
        rows = self._rows(rows)
        present = self.p_present(rows)
        with np.errstate(divide="ignore"):
            return (self.log_evidence[rows] + np.log(present),
                    self.log_evidence[rows] + np.log1p(-present))

    def _log_odds(self, rows: np.ndarray) -> np.ndarray:
        present, absent = self.log_joints(rows)
        return present - absent

    def belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m, card)`` filtered marginal of the (first) hypothesis variable."""
        return self.marginal(self._hypothesis()[0], rows)

    def predicted_belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m, card)`` the hypothesis variable one step ahead, ``P(X_{t+1} | e_1:t)``, for a
        target that is static or moves by a transition matrix of its own state."""
        name = self._hypothesis()[0]
        cpd = self.model.transition_cpd(name)
        belief = self.belief(rows)
        if isinstance(cpd, StaticCPD):
            return belief
        if isinstance(cpd, TransitionCPD):
            return np.asarray(cpd.matrix @ belief.T).T
        raise ValueError(f"the predicted belief needs {name!r} to be static or to move by its own "
                         f"previous state only, got a {cpd.kind} CPD")

    def most_probable_cells(self, rows: ArrayLike | None = None) -> np.ndarray:
        """Per run, the most probable hypothesis state other than ``absent`` (ties, within
        :data:`~rocsafe_dbn.inference.ties.TIE_RTOL`: the lowest index)."""
        belief = self.belief(rows).copy()
        belief[:, self._absent_value] = -np.inf
        return first_best(belief)

    def exclude(self, rows: ArrayLike, cells: ArrayLike) -> None:
        """Condition runs on "no target at ``cells``" of the single hypothesis variable."""
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size == 0:
            return
        name = self._hypothesis()[0]
        cells = np.asarray(cells, dtype=np.int64)
        if name in self._exact_axis:
            assert self.conditioned is not None
            keep = np.arange(self.cards[name])[None, :] != cells[:, None]
            updated = self.conditioned[rows] * self._along(keep[:, None, :], name)
            mass = self._sum_exact(updated)
            with np.errstate(divide="ignore", invalid="ignore"):
                self.conditioned[rows] = updated / np.where(mass > 0, mass, 1.0)[
                    (..., *([None] * len(self.exact)))]
                log_likelihood = np.log(mass)
        else:
            with np.errstate(divide="ignore"):
                log_likelihood = np.log(self.particles[name][rows] != cells[:, None]).astype(float)
        self._reweight(rows, log_likelihood, f"excluding the found cell {cells.tolist()}")
        self._maybe_resample(rows)

    def update(self, rows: ArrayLike, cells: ArrayLike, readings: ArrayLike,
               fpr: float | np.ndarray, fnr: float | np.ndarray) -> np.ndarray:
        """Condition runs on a binary reading at target states ``cells`` of this slice (no
        transition) by a detector of rates ``fpr``/``fnr`` (scalars or one per row); returns
        the ``(m,)`` log-normaliser estimates."""
        rows = np.asarray(rows, dtype=np.int64)
        target = self._hypothesis()[0]
        card = self.cards[target]
        cells = np.broadcast_to(np.asarray(cells, dtype=np.int64), rows.shape)
        readings = np.broadcast_to(np.asarray(readings, dtype=np.int64), rows.shape)
        rates = np.stack(np.broadcast_arrays(np.asarray(fpr, dtype=float),
                                             np.asarray(fnr, dtype=float), rows), axis=1)[:, :2]
        out = np.empty(len(rows))
        # One detector per distinct pair of rates: its location is the target state itself.
        unique, inverse = np.unique(rates, axis=0, return_inverse=True)
        for g, (f, m) in enumerate(unique):
            pick = np.flatnonzero(inverse.ravel() == g)
            sensor = BinarySensorCPD("_reading", ("_cell", target), fpr=float(f), fnr=float(m),
                                     match=tuple(range(card)))
            out[pick] = self.apply_reading(rows[pick], cells[pick], readings[pick], sensor)
        return out

    def apply_reading(self, rows: ArrayLike, cells: ArrayLike, readings: ArrayLike,
                      sensor: BinarySensorCPD) -> np.ndarray:
        """Condition runs on a reading of ``sensor`` taken at known location states ``cells``
        in this slice (another agent's reading of the same step); no transition."""
        rows = np.asarray(rows, dtype=np.int64)
        m = len(rows)
        now = {n: v[rows].ravel() for n, v in self.particles.items()}
        factor = self._factor(sensor, self._expand(readings, m), now, location=self._expand(cells, m))
        if factor.ndim == 1:
            with np.errstate(divide="ignore"):
                log_likelihood = np.log(factor)
        else:
            assert self.conditioned is not None
            updated = self.conditioned[rows].reshape(m * self.width, *self.exact_shape) * factor
            mass = self._sum_exact(updated)
            with np.errstate(divide="ignore", invalid="ignore"):
                log_likelihood = np.log(mass)
                updated = updated / np.where(mass > 0, mass, 1.0)[(..., *([None] * len(self.exact)))]
            self.conditioned[rows] = updated.reshape(m, self.width, *self.exact_shape)
        increment = self._reweight(rows, log_likelihood.reshape(m, self.width), "a shared reading")
        self._maybe_resample(rows)
        return increment

    def known(self, rows: ArrayLike | None = None) -> dict[str, np.ndarray]:
        """The known (deterministic given controls) hidden variables' states per run."""
        rows = self._rows(rows)
        return {n: self.particles[n][rows, 0] for n in self.lowered.known if n in self.particles}


class ParticleFilter:
    """A particle filter of one run, with the exact filter's interface.

    Parameters are those of :class:`BatchParticleFilter` for one run (``initial`` gives one
    state per variable).

    Examples
    --------
    >>> from rocsafe_dbn.models import search_model
    >>> f = ParticleFilter(search_model(2, 2, fpr=0.2, fnr=0.15), 100, np.random.default_rng(0))
    >>> _ = f.update((0, 1), 1)
    >>> round(f.p_present, 4)  # a static target is conditioned exactly: the exact filter's 0.6444
    0.6444
    """

    def __init__(self, model: TwoTBN, n_particles: int, rng: np.random.Generator,
                 resample: Resampling | str = Resampling.SYSTEMATIC, ess_threshold: float = 0.5,
                 initial: Mapping[str, int | str] | None = None,
                 rao_blackwellise: bool = True) -> None:
        by_name = model.by_name
        overrides = {}
        for name, state in (initial or {}).items():
            if name not in by_name:
                raise ValueError(f"initial state given for {name!r}, which is not a variable of "
                                 f"model {model.name!r}")
            overrides[name] = by_name[name].state_index(state)
        self.model = model
        self.batch = BatchParticleFilter(model, 1, n_particles, rng, resample, ess_threshold,
                                         initial=overrides, rao_blackwellise=rao_blackwellise)
        self._steps = 0

    @property
    def n_particles(self) -> int:
        return self.batch.n_particles

    @property
    def steps(self) -> int:
        return self._steps

    def step(self, controls: Mapping[str, int | str], evidence: Mapping[str, int | str] | None = None) -> float:
        """Advance one slice; returns the estimated ``log P(e_t | e_1:t-1, u_1:t)``."""
        lowered = self.batch.lowered
        controls_index = lowered.controls_index(controls)
        evidence_index = lowered.evidence_index(evidence or {})
        increment = self.batch.step([0], {n: [v] for n, v in controls_index.items()},
                                    {n: [v] for n, v in evidence_index.items()})
        self._steps += 1
        return float(increment[0])

    def update(self, cell: int | tuple[int, int], reading: int, agent: int = 0) -> float:
        """Search-model shorthand: agent ``agent`` moves to ``cell`` and reads ``reading``."""
        known = {n: int(v[0]) for n, v in self.batch.known([0]).items()}
        controls, evidence = search_inputs(self.model, cell, reading, agent, known)
        return self.step(controls, evidence)

    @property
    def log_evidence(self) -> float:
        """The estimate of ``log P(e_1:t | u_1:t)`` (its exponential is unbiased)."""
        return float(self.batch.log_evidence[0])

    @property
    def ess(self) -> float:
        """Effective sample size of the current weights."""
        return float(self.batch.ess([0])[0])

    @property
    def prior_log_odds(self) -> float:
        """The prior log-odds of presence (an estimate when the target is sampled)."""
        return float(self.batch.prior_log_odds[0])

    @property
    def log_joint_present(self) -> float:
        """The estimate of ``log P(e_1:t, target present | u_1:t)``."""
        return float(self.batch.log_joints([0])[0][0])

    @property
    def log_joint_absent(self) -> float:
        """The estimate of ``log P(e_1:t, no target | u_1:t)``."""
        return float(self.batch.log_joints([0])[1][0])

    def log_joints(self) -> tuple[float, float]:
        """``(log_joint_present, log_joint_absent)``: what the SPRT reads."""
        present, absent = self.batch.log_joints([0])
        return float(present[0]), float(absent[0])

    @property
    def known(self) -> dict[str, int]:
        return {n: int(v[0]) for n, v in self.batch.known([0]).items()}

    def marginal(self, name: str) -> np.ndarray:
        return self.batch.marginal(name, [0])[0]

    @property
    def belief(self) -> np.ndarray:
        """Marginal of the (first) hypothesis variable (``absent`` last for the search models)."""
        return self.batch.belief([0])[0]

    @property
    def p_present(self) -> float:
        return float(self.batch.p_present([0])[0])

    @property
    def most_probable_cell(self) -> int:
        return int(self.batch.most_probable_cells([0])[0])

    def predicted_belief(self) -> np.ndarray:
        return self.batch.predicted_belief([0])[0]

    def exclude(self, state: int) -> None:
        self.batch.exclude([0], [int(state)])
