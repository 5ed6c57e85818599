"""The most probable explanation: the jointly most probable hidden trajectory (Viterbi).

Given controls ``u_1:T`` and evidence ``e_1:T``, find

    h*_0:T = argmax_h P(h_0:T, e_1:T | u_1:T)

by max-product over the lowered model, in log space:

    delta_0(x) = log P(X_0 = x),
    delta_t(x) = log P(e_t | x, u_t) + max_x' [log P(x | x', u_t) + delta_{t-1}(x')],

then back-tracking the arg-maxes. Known variables (deterministic given the controls) take their
propagated values; the maximisation runs over the tracked joint, whose transition is made dense
one step at a time (``S x S`` for ``S`` tracked states), so the models are small to moderate
(at most :data:`MAX_MPE_STATES` tracked states). The toolkit's own code.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from rocsafe_dbn.inference.lowering import LoweredModel
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import Role

#: Largest tracked joint (states per slice) the dense max-product takes: 4096^2 floats = 128 MiB.
MAX_MPE_STATES = 4096


@dataclass(frozen=True)
class Explanation:
    """A hidden trajectory and its probability.

    Attributes
    ----------
    variables:
        Every hidden variable of the model, in declaration order.
    states:
        ``(T + 1, len(variables))`` int array: ``states[t, j]`` is the state of ``variables[j]``
        in slice ``t`` (slice 0 is B0's).
    log_probability:
        ``log P(h_0:T, e_1:T | u_1:T)`` of this trajectory: the joint with the evidence, so it is
        at most the log-evidence.
    """

    variables: tuple[str, ...]
    states: np.ndarray
    log_probability: float

    def of(self, name: str) -> np.ndarray:
        """``(T + 1,)`` states of one hidden variable along the trajectory."""
        if name not in self.variables:
            raise ValueError(f"{name!r} is not a hidden variable; hidden: {list(self.variables)}")
        return self.states[:, self.variables.index(name)]


def most_probable_explanation(model: TwoTBN, controls: Sequence[Mapping[str, int | str]],
                              evidence: Sequence[Mapping[str, int | str]],
                              initial: Mapping[str, int | str] | None = None) -> Explanation:
    """The jointly most probable hidden trajectory given controls and evidence.

    Parameters
    ----------
    model:
        Any declared :class:`TwoTBN`.
    controls, evidence:
        One mapping per slice ``1..T`` (an evidence variable left out is unobserved).
    initial:
        Optional slice-0 states overriding B0 (as for :class:`~rocsafe_dbn.inference.ExactFilter`).

    Ties go to the lowest flat index of the tracked joint.

    Examples
    --------
    >>> from rocsafe_dbn.models import search_model
    >>> model = search_model(1, 2, fpr=0.1, fnr=0.1, p_present=0.5)
    >>> best = most_probable_explanation(model, [{"Action": 1}] * 2, [{"SensorReading": 1}] * 2)
    >>> best.of("TargetLoc").tolist()  # two positive readings at cell 1: the target is there
    [1, 1, 1]
    >>> round(best.log_probability, 4)  # log(0.25 * 0.9 * 0.9): P(cell 1) times two hits
    -1.597
    """
    if len(controls) != len(evidence):
        raise ValueError(f"{len(controls)} control settings but {len(evidence)} evidence settings")
    lowered = LoweredModel(model, initial)
    size = int(np.prod(lowered.shape, dtype=np.int64))
    if size > MAX_MPE_STATES:
        raise ValueError(
            f"the most probable explanation needs the dense transition of the {size} joint states "
            f"of {list(lowered.tracked)}; at most {MAX_MPE_STATES} are allowed")
    known = lowered.initial_known()
    known_path = [known]
    with np.errstate(divide="ignore"):
        delta = np.log(lowered.prior().ravel())
    back: list[np.ndarray] = []
    identity = np.eye(size).reshape((size, *lowered.shape))
    for u, e in zip(controls, evidence, strict=True):
        now = lowered.advance_known(known, lowered.controls_index(u))
        operator = lowered.transition(known, now)
        # Row x' of the batch forward of the basis is P(X_t = . | X_{t-1} = x').
        dense = operator.forward_batch(identity).reshape(size, size)
        likelihood = lowered.likelihood(now, lowered.evidence_index(e))
        with np.errstate(divide="ignore"):
            scores = delta[:, None] + np.log(dense)
            log_likelihood = (np.zeros(size) if likelihood is None
                              else np.log(np.broadcast_to(likelihood, lowered.shape).ravel()))
        best = np.argmax(scores, axis=0)
        delta = scores[best, np.arange(size)] + log_likelihood
        back.append(best)
        known = now
        known_path.append(known)
    if not np.isfinite(delta.max()):
        raise ValueError("the evidence has zero probability under the model")
    flat = [int(np.argmax(delta))]
    log_probability = float(delta[flat[0]])
    for best in reversed(back):
        flat.append(int(best[flat[-1]]))
    flat.reverse()
    hidden = model.names(Role.HIDDEN)
    states = np.zeros((len(flat), len(hidden)), dtype=np.int64)
    for t, index in enumerate(flat):
        tracked = np.unravel_index(index, lowered.shape) if lowered.shape else ()
        values = dict(zip(lowered.tracked, (int(v) for v in tracked), strict=True))
        values.update({n: known_path[t][n] for n in lowered.known})
        states[t] = [values[n] for n in hidden]
    states.setflags(write=False)
    return Explanation(hidden, states, log_probability)
