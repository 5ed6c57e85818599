"""Expectation-maximisation for CPDs whose families include hidden variables.

E step: for every sequence, forward-backward with the exact filter's compiled model under the
current parameters (batched over sequences; equal to
:meth:`~rocsafe_dbn.inference.ExactFilter.smooth`, which the tests check) gives the smoothed slice joints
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

from rocsafe_dbn.inference.lowering import LoweredModel, TransitionOperator, apply_along_axis
from rocsafe_dbn.learning.data import Trajectory, TrajectoryTable
from rocsafe_dbn.learning.estimate import estimate, family_cards, family_shape, learnable_cpds
from rocsafe_dbn.models.cpds import CPD
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import Role

#: Most entries (sequences x slices x joint states) smoothed at once by the E step: logs of
#: any length are smoothed in batches of this size, so memory does not grow with the file.
E_STEP_BATCH_ENTRIES = 2**22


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
    """The E step: expected family counts of ``cpds`` and the total log-likelihood.

    Sequences of the same length are smoothed together (:func:`smooth_batch`), in batches of
    at most :data:`E_STEP_BATCH_ENTRIES` entries.
    """
    counts = [np.zeros(family_shape(model, cpd)) for cpd in cpds]
    total = 0.0
    # Grouped by index, each batch's trajectories taken only when it is smoothed (a
    # TrajectoryTable builds them on demand, so the log is never held as objects).
    lengths = trajectories.steps if isinstance(trajectories, TrajectoryTable) else \
        [t.steps for t in trajectories]
    by_length: dict[int, list[int]] = {}
    for i, steps in enumerate(np.asarray(lengths, dtype=np.int64).tolist()):
        by_length.setdefault(steps, []).append(i)
    compiled = LoweredModel(model)
    tracked = compiled.tracked
    size = int(np.prod(compiled.shape, dtype=np.int64))
    batches = []
    for steps, same in by_length.items():
        # smooth_batch holds ~3 arrays of (R, T + 1, *shape): a batch is bounded, not the file.
        per_batch = max(1, E_STEP_BATCH_ENTRIES // ((steps + 1) * size))
        batches += [same[i:i + per_batch] for i in range(0, len(same), per_batch)]
    for indices in batches:
        group = [trajectories[i] for i in indices]
        smoothed, known, log_evidence = smooth_batch(compiled, group)
        total += float(log_evidence.sum())
        for cpd, count in zip(cpds, counts, strict=True):
            observed = np.stack([t.values.get(cpd.variable, np.full(t.steps + 1, -1)) for t in group])
            hidden_parents = [p for p in cpd.parents if p in tracked]
            known_parents = [p for p in cpd.parents if p not in tracked]
            # Axes of the counts as [variable, known parents..., hidden parents...].
            order = [0, *(1 + cpd.parents.index(p) for p in known_parents),
                     *(1 + cpd.parents.index(p) for p in hidden_parents)]
            view = np.transpose(count, order)
            tracked_order = [n for n in tracked if n in hidden_parents]
            for t in range(1, len(smoothed)):
                rows = np.flatnonzero(observed[:, t] >= 0)
                if not len(rows):
                    continue
                joint = smoothed[t][rows]
                drop = tuple(1 + i for i, n in enumerate(tracked) if n not in hidden_parents)
                marginal = joint.sum(axis=drop) if drop else joint
                marginal = np.transpose(marginal, [0, *(1 + tracked_order.index(p)
                                                        for p in hidden_parents)])
                index = (observed[rows, t], *(known[t][p][rows] for p in known_parents))
                np.add.at(view, index, marginal)
    return counts, total


def _backward_batch(operator: TransitionOperator, messages: np.ndarray) -> np.ndarray:
    """:meth:`TransitionOperator.backward` of many messages at once (axis 0 indexes them)."""
    if operator.factors:
        inputs, output = operator.backward_spec.split("->")
        first, *rest = inputs.split(",")
        spec = ",".join(["..." + first, *rest]) + "->..." + output
        messages = np.einsum(spec, messages, *operator.factors, optimize=True)
    for axis, matrix in operator.sparse:
        messages = apply_along_axis(matrix.T.tocsr(), messages, axis + 1)
    return messages


def _advance(compiled: LoweredModel, names_known: list[str], key: np.ndarray,
             likelihoods: dict[tuple, np.ndarray | None]
             ) -> tuple[dict[str, int], TransitionOperator, np.ndarray | None]:
    """Known values, operator and likelihood of one row key (previous known, controls, evidence)."""
    k, c = len(names_known), len(compiled.controls)
    previous = dict(zip(names_known, (int(v) for v in key[:k]), strict=True))
    u = dict(zip(compiled.controls, (int(v) for v in key[k:k + c]), strict=True))
    seen = {e: int(v) for e, v in zip(compiled.evidence, key[k + c:], strict=True) if v >= 0}
    now = compiled.advance_known(previous, u)
    operator = compiled.transition(previous, now)
    likelihood_key = (tuple(now[n] for n in names_known), tuple(sorted(seen.items())))
    if likelihood_key not in likelihoods:
        likelihoods[likelihood_key] = compiled.likelihood(now, seen)
    return now, operator, likelihoods[likelihood_key]


def smooth_batch(compiled: LoweredModel, trajectories: Sequence[Trajectory]
                 ) -> tuple[list[np.ndarray], list[dict[str, np.ndarray]], np.ndarray]:
    """Forward-backward for ``R`` sequences of equal length ``T`` at once.

    Returns the smoothed joints ``P(X_t | e_1:T)`` (``T + 1`` arrays ``(R, *shape)`` over the
    tracked variables), the known variables' states per slice (``{name: (R,)}``) and the
    ``(R,)`` log-evidences. Rows are grouped by the known values and evidence they share, so
    a step costs one transition and one likelihood per distinct group, as in the batched filter.
    """
    R, T = len(trajectories), trajectories[0].steps
    controls = {u: np.stack([t.values[u] for t in trajectories]) for u in compiled.controls}
    evidence = {e: np.stack([t.values.get(e, np.full(T + 1, -1)) for t in trajectories])
                for e in compiled.evidence}
    start = compiled.initial_known()
    known = [{n: np.full(R, v, dtype=np.int64) for n, v in start.items()}]
    alpha = [np.broadcast_to(compiled.prior(), (R, *compiled.shape)).copy()]
    log_evidence = np.zeros(R)
    steps: list[list[tuple[np.ndarray, TransitionOperator, np.ndarray | None]]] = []
    names_known = list(start)
    memo: dict[tuple, tuple[dict[str, int], TransitionOperator, np.ndarray | None]] = {}
    likelihoods: dict[tuple, np.ndarray | None] = {}
    for t in range(1, T + 1):
        keys = np.stack([known[-1][n] for n in names_known]
                        + [controls[u][:, t] for u in compiled.controls]
                        + [evidence[e][:, t] for e in compiled.evidence], axis=1) \
            if names_known or compiled.controls or compiled.evidence else np.zeros((R, 0))
        unique, inverse = np.unique(keys, axis=0, return_inverse=True)
        inverse = inverse.ravel()
        now_known = {n: np.empty(R, dtype=np.int64) for n in names_known}
        # Rows that share the transition operator and the likelihood are advanced together.
        members: dict[tuple[int, int], list[np.ndarray]] = {}
        pieces: dict[tuple[int, int], tuple[TransitionOperator, np.ndarray | None]] = {}
        for g, key in enumerate(unique):
            rows = np.flatnonzero(inverse == g)
            entry = memo.get(tuple(key))
            if entry is None:
                entry = _advance(compiled, names_known, key, likelihoods)
                memo[tuple(key)] = entry
            now, operator, likelihood = entry
            for n in names_known:
                now_known[n][rows] = now[n]
            group = (id(operator), id(likelihood))
            members.setdefault(group, []).append(rows)
            pieces[group] = (operator, likelihood)
        updated = np.empty((R, *compiled.shape))
        groups = []
        for group, parts in members.items():
            rows = np.concatenate(parts)
            operator, likelihood = pieces[group]
            predicted = operator.forward_batch(alpha[-1][rows])
            updated[rows] = predicted if likelihood is None else predicted * likelihood
            groups.append((rows, operator, likelihood))
        totals = updated.reshape(R, -1).sum(axis=1)
        if not (totals > 0).all():
            bad = int(np.argmin(totals > 0))
            raise ValueError(f"sequence {bad} has zero probability under the model at step {t}")
        alpha.append(updated / totals.reshape((R,) + (1,) * len(compiled.shape)))
        log_evidence += np.log(totals)
        known.append(now_known)
        steps.append(groups)
    smoothed = [alpha[-1]]
    beta = np.ones((R, *compiled.shape))
    for t in range(T, 0, -1):
        previous_beta = np.empty_like(beta)
        for rows, operator, likelihood in steps[t - 1]:
            message = beta[rows] if likelihood is None else beta[rows] * likelihood
            previous_beta[rows] = _backward_batch(operator, message)
        scale = previous_beta.reshape(R, -1).max(axis=1)
        beta = previous_beta / scale.reshape((R,) + (1,) * len(compiled.shape))
        posterior = alpha[t - 1] * beta
        smoothed.append(posterior / posterior.reshape(R, -1).sum(axis=1).reshape(
            (R,) + (1,) * len(compiled.shape)))
    return smoothed[::-1], known, log_evidence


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
    for name in learn:
        if model.variable(name).role is Role.HIDDEN:
            raise ValueError(f"EM here learns evidence CPDs; {name!r} is hidden: learn it "
                             "from complete data (fit_complete)")
    cpds = learnable_cpds(model, learn)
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
