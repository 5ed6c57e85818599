"""Expectation-maximisation for CPDs whose families include hidden variables.

E step: for every sequence, forward-backward with the exact filter under the current model
(:meth:`~rocsafe_dbn.inference.ExactFilter.smooth`) gives the smoothed slice joints
``P(X_t | e_1:T, u_1:T)`` over the tracked hidden variables; the expected family counts of an
evidence CPD are, per slice with its reading observed, the smoothed marginal of its hidden
parents placed at the observed reading and the known parents' states. The sum of the sequences'
log-evidences is the log-likelihood of the current parameters.

M step: the closed-form estimates of :mod:`rocsafe_dbn.learning.estimate` from those counts,
so a structured CPD keeps its structure (a ``BinarySensorCPD`` learns its ``fpr``/``fnr``).

With ``pseudo_count = 0`` each iteration never decreases the log-likelihood (Dempster, Laird
and Rubin, 1977); the log-likelihood of every iteration is returned. Learned CPDs must be of
evidence variables (the sensor); hidden variables' CPDs are learned from complete data
(:func:`~rocsafe_dbn.learning.fit_complete`). The toolkit's own code.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rocsafe_dbn.inference.exact import ExactFilter
from rocsafe_dbn.learning.data import Trajectory
from rocsafe_dbn.learning.estimate import estimate, family_cards, family_shape, learnable_cpds
from rocsafe_dbn.models.cpds import CPD
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import Role


@dataclass(frozen=True)
class EMResult:
    """The fitted model and the path that led to it.

    Attributes
    ----------
    model:
        The model with the learned CPDs at their final estimates.
    log_likelihoods:
        ``log P(e | u)`` of all sequences under the parameters of iteration ``0, 1, ...``
        (iteration 0 is the starting model); ``model`` has the last one when ``converged``,
        else the parameters one M step beyond it.
    converged:
        Whether the relative change fell below the tolerance before the iteration cap.
    """

    model: TwoTBN
    log_likelihoods: tuple[float, ...]
    converged: bool

    @property
    def iterations(self) -> int:
        """M steps taken."""
        return len(self.log_likelihoods) - 1 if self.converged else len(self.log_likelihoods)


def expected_counts(model: TwoTBN, cpds: Sequence[CPD],
                    trajectories: Sequence[Trajectory]) -> tuple[list[np.ndarray], float]:
    """The E step: expected family counts of ``cpds`` and the total log-likelihood."""
    counts = [np.zeros(family_shape(model, cpd)) for cpd in cpds]
    total = 0.0
    for trajectory in trajectories:
        filt = ExactFilter(model, keep_history=True)
        known = [filt.known]
        for t in range(1, trajectory.steps + 1):
            filt.step(trajectory.controls(model, t), trajectory.evidence(model, t))
            known.append(filt.known)
        total += filt.log_evidence
        smoothed = filt.smooth()
        tracked = filt.tracked
        for cpd, count in zip(cpds, counts, strict=True):
            observed = trajectory.values.get(cpd.variable)
            if observed is None:
                continue
            hidden_parents = [p for p in cpd.parents if p in tracked]
            for t in range(1, trajectory.steps + 1):
                if observed[t] < 0:
                    continue
                joint = smoothed[t]
                drop = tuple(i for i, n in enumerate(tracked) if n not in hidden_parents)
                marginal = joint.sum(axis=drop) if drop else joint
                order = [n for n in tracked if n in hidden_parents]
                marginal = np.transpose(marginal, [order.index(p) for p in hidden_parents])
                index = tuple([int(observed[t])] + [slice(None) if p in tracked else known[t][p]
                                                    for p in cpd.parents])
                count[index] += marginal
    return counts, total


def fit_em(model: TwoTBN, trajectories: Sequence[Trajectory], learn: Sequence[str],
           tolerance: float = 1e-8, max_iterations: int = 200, pseudo_count: float = 0.0) -> EMResult:
    """Learn the CPDs of the evidence variables ``learn`` from sequences with hidden variables.

    Parameters
    ----------
    model:
        The starting model (its other CPDs are kept fixed).
    trajectories:
        The observed sequences (controls at every slice, evidence where observed); hidden
        variables may be absent.
    learn:
        Evidence variables whose transition CPD is re-estimated.
    tolerance:
        Stop when the log-likelihood rises by less than ``tolerance * |log-likelihood|``.
    max_iterations:
        Most M steps.
    pseudo_count:
        Dirichlet pseudo-count of the M step (``0``: maximum likelihood).

    Examples
    --------
    >>> from rocsafe_dbn.models import search_model
    >>> truth = search_model(2, 2, fpr=0.1, fnr=0.2)
    >>> logs = [Trajectory({"Action": [-1, 0, 1, 2, 3, 0], "SensorReading": [-1, 0, 0, 1, 0, 0]})]
    >>> result = fit_em(search_model(2, 2, fpr=0.3, fnr=0.3), logs, ["SensorReading"])
    >>> all(b >= a - 1e-9 for a, b in zip(result.log_likelihoods, result.log_likelihoods[1:]))
    True
    """
    if not (isinstance(max_iterations, int) and max_iterations >= 1):
        raise ValueError(f"max_iterations must be a positive integer, got {max_iterations!r}")
    if not tolerance >= 0:
        raise ValueError(f"tolerance must be >= 0, got {tolerance!r}")
    if not trajectories:
        raise ValueError("no sequences to learn from")
    cpds = learnable_cpds(model, learn)
    evidence = set(model.names(Role.EVIDENCE))
    for cpd in cpds:
        if cpd.variable not in evidence:
            raise ValueError(f"EM here learns evidence CPDs; {cpd.variable!r} is hidden: learn it "
                             "from complete data (fit_complete)")
    for trajectory in trajectories:
        trajectory.check(model)
    history: list[float] = []
    converged = False
    for _ in range(max_iterations + 1):
        cpds = [model.transition_cpd(c.variable) for c in cpds]
        counts, log_likelihood = expected_counts(model, cpds, trajectories)
        if history and log_likelihood - history[-1] <= tolerance * abs(log_likelihood):
            history.append(log_likelihood)
            converged = True
            break
        history.append(log_likelihood)
        if len(history) > max_iterations:
            break
        for cpd, count in zip(cpds, counts, strict=True):
            model = model.with_cpd(estimate(cpd, count, pseudo_count, family_cards(model, cpd)))
    return EMResult(model, tuple(history), converged)
