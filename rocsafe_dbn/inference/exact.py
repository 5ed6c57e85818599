"""The generic exact filter: forward filtering, evidence likelihood, prediction and smoothing
on any declared discrete 2-TBN with observed controls (docs/concepts/filters.md).

    bel_t(x) = eta_t * P(e_t | x, u_t) * sum_x' P(x | x', u_t) bel_{t-1}(x'),
    log P(e_1:t | u_1:t) = sum_s log(1 / eta_s).

Beliefs are joints over the *tracked* hidden variables (see
:class:`~rocsafe_dbn.inference.lowered.LoweredModel`); they are renormalised every step,
and every step returns its log normaliser.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from rocsafe_dbn.inference.lowering import LoweredModel, TransitionOperator, check_exact_size
from rocsafe_dbn.inference.ties import first_best
from rocsafe_dbn.models.cpds import StaticCPD, TransitionCPD
from rocsafe_dbn.models.network import Hypothesis, TwoTBN


@dataclass(frozen=True)
class _Step:
    """What one filtering step used, kept for smoothing."""

    operator: TransitionOperator
    likelihood: np.ndarray | None
    controls: dict[str, int]


def search_inputs(model: TwoTBN, cell: int | tuple[int, int], reading: int, agent: int,
                  locations: Mapping[str, int]) -> tuple[dict[str, int], dict[str, int]]:
    """Controls and evidence of "agent ``agent`` moved to ``cell`` and read ``reading``".

    Every other agent moves to the cell it is in (``locations``) and reads nothing.
    """
    layout = model.layout
    if layout is None:
        raise ValueError(f"model {model.name!r} is not a search model: use step(controls, evidence)")
    if not 0 <= agent < len(layout.actions):
        raise ValueError(f"agent {agent} out of range 0..{len(layout.actions) - 1}")
    if reading not in (0, 1, True, False):
        raise ValueError(f"a binary reading is 0 or 1, got {reading!r}")
    index = layout.grid.index(cell)
    controls = {action: locations[loc] for action, loc in zip(layout.actions, layout.locations)}
    controls[layout.actions[agent]] = index
    return controls, {layout.readings[agent]: int(reading)}


class ExactFilter:
    """Online exact filtering of a declared 2-TBN.

    Parameters
    ----------
    model:
        Any declared :class:`TwoTBN`.
    initial:
        Optional slice-0 states ``{name: state}`` overriding B0.
    keep_history:
        Keep every step's filtered joint and operator, which :meth:`smooth` needs (memory
        grows with the number of steps: about 2.6 kB per step at 10 x 10). Off by default,
        so a long search holds one joint only.

    Examples
    --------
    >>> from rocsafe_dbn.models import search_model
    >>> f = ExactFilter(search_model(2, 2, fpr=0.2, fnr=0.15))
    >>> _ = f.update((0, 1), 1)
    >>> round(f.p_present, 4)  # (0.125*0.85 + 0.375*0.2) / (0.125*0.85 + 0.375*0.2 + 0.5*0.2)
    0.6444
    """

    def __init__(self, model: TwoTBN, initial: Mapping[str, int | str] | None = None,
                 keep_history: bool = False) -> None:
        self.model = model
        self.lowered = LoweredModel(model, initial)
        check_exact_size(self.lowered)
        self.keep_history = bool(keep_history)
        self._known = self.lowered.initial_known()
        self._joint = self.lowered.prior()
        self._log_evidence = 0.0
        self._step_count = 0
        self._last_controls: dict[str, int] | None = None
        self._steps: list[_Step] = []
        self._filtered: list[np.ndarray] = [self._joint]
        self._absent = self.lowered.absent_mask() if model.hypothesis is not None else None
        self.prior_log_odds = self._log_odds(self._joint) if self._absent is not None else float("nan")

    @property
    def compiled(self) -> LoweredModel:
        """Deprecated: :attr:`lowered` (the model lowered to arrays)."""
        warnings.warn(f"{type(self).__name__}.compiled is deprecated; use .lowered",
                      DeprecationWarning, stacklevel=2)
        return self.lowered

    # ---- state --------------------------------------------------------------------------

    @property
    def tracked(self) -> tuple[str, ...]:
        """Names of the tracked hidden variables, in the axis order of :attr:`joint`."""
        return self.lowered.tracked

    @property
    def joint(self) -> np.ndarray:
        """The filtered joint over the tracked variables (a copy)."""
        return self._joint.copy()

    @property
    def known(self) -> dict[str, int]:
        """Current states of the known (deterministic given controls) hidden variables."""
        return {n: v for n, v in self._known.items() if n in self.lowered.known}

    @property
    def log_evidence(self) -> float:
        """``log P(e_1:t | u_1:t)``."""
        return self._log_evidence

    @property
    def steps(self) -> int:
        return self._step_count

    def marginal(self, name: str) -> np.ndarray:
        """Filtered marginal of a hidden variable (one-hot for a known one)."""
        if name in self.lowered.known:
            return np.eye(self.lowered.cards[name])[self._known[name]]
        axis = self.lowered.axis(name)
        others = tuple(i for i in range(self._joint.ndim) if i != axis)
        return self._joint.sum(axis=others)

    @property
    def belief(self) -> np.ndarray:
        """Marginal of the (first) hypothesis variable: for the search model the length-``n+1``
        TargetLoc belief, ``absent`` last."""
        if self.model.hypothesis is None:
            raise ValueError(f"model {self.model.name!r} declares no hypothesis variable; use marginal()")
        return self.marginal(self.model.hypothesis.variables[0])

    @property
    def p_present(self) -> float:
        """Posterior probability that a target is present."""
        return float(self._joint[~self._require_absent()].sum())

    @property
    def log_joint_present(self) -> float:
        """``log P(e_1:t, target present | u_1:t)``."""
        return self._log_evidence + float(np.log(self._joint[~self._require_absent()].sum()))

    @property
    def log_joint_absent(self) -> float:
        """``log P(e_1:t, no target | u_1:t)``."""
        return self._log_evidence + float(np.log(self._joint[self._require_absent()].sum()))

    def log_joints(self) -> tuple[float, float]:
        """``(log_joint_present, log_joint_absent)``: what the SPRT reads."""
        return self.log_joint_present, self.log_joint_absent

    def _require_absent(self) -> np.ndarray:
        if self._absent is None:
            raise ValueError(f"model {self.model.name!r} declares no hypothesis (target present/absent)")
        return self._absent

    def _log_odds(self, joint: np.ndarray) -> float:
        with np.errstate(divide="ignore"):
            absent = self._require_absent()
            return float(np.log(joint[~absent].sum()) - np.log(joint[absent].sum()))

    # ---- filtering ----------------------------------------------------------------------

    def step(self, controls: Mapping[str, int | str], evidence: Mapping[str, int | str] | None = None) -> float:
        """Advance one slice with the given controls and (possibly partial) evidence.

        Returns the step's log normaliser ``log P(e_t | e_1:t-1, u_1:t)``.
        """
        lowered = self.lowered
        controls_index = lowered.controls_index(controls)
        evidence_index = lowered.evidence_index(evidence or {})
        now = lowered.advance_known(self._known, controls_index)
        operator = lowered.transition(self._known, now)
        predicted = operator.forward(self._joint)
        likelihood = lowered.likelihood(now, evidence_index)
        updated = predicted if likelihood is None else predicted * likelihood
        total = float(updated.sum())
        if not total > 0:
            raise ValueError(
                f"the evidence {dict(evidence or {})} has zero probability under the model at step "
                f"{self.steps + 1}"
            )
        self._joint = updated / total
        self._known = now
        self._log_evidence += np.log(total)
        self._step_count += 1
        self._last_controls = controls_index
        if self.keep_history:
            self._steps.append(_Step(operator, likelihood, controls_index))
            self._filtered.append(self._joint)
        return float(np.log(total))

    def update(self, cell: int | tuple[int, int], reading: int, agent: int = 0) -> float:
        """Search-model shorthand: agent ``agent`` moves to ``cell`` and reads ``reading``."""
        controls, evidence = search_inputs(self.model, cell, reading, agent, self._known)
        return self.step(controls, evidence)

    # ---- the sequential search ----------------------------------------------------------

    @property
    def most_probable_cell(self) -> int:
        """The most probable target state other than ``absent`` (ties, within
        :data:`~rocsafe_dbn.inference.ties.TIE_RTOL`: the lowest index)."""
        belief = self.belief.copy()
        belief[self._hypothesis().absent] = -np.inf
        return int(first_best(belief[None, :])[0])

    def exclude(self, state: int) -> None:
        """Condition on "no target in ``state``" of the hypothesis variable (the sequential
        search's restart after a found cell); the evidence becomes ``P(e, not there)``."""
        hypothesis = self._hypothesis()
        name = hypothesis.variables[0]
        if len(hypothesis.variables) != 1:
            raise ValueError("exclude() needs a hypothesis on one variable")
        keep = np.arange(self.lowered.cards[name]) != int(state)
        shape = [1] * self._joint.ndim
        axis = self.lowered.axis(name)
        shape[axis] = len(keep)
        updated = self._joint * keep.reshape(shape)
        total = float(updated.sum())
        if not total > 0:
            raise ValueError(f"excluding state {state} leaves no probability")
        self._joint = updated / total
        self._log_evidence += np.log(total)

    def predicted_belief(self) -> np.ndarray:
        """The hypothesis variable one step ahead, ``P(X_{t+1} | e_1:t)`` (for a static target,
        :attr:`belief`; otherwise under the last controls): what a strategy chooses from."""
        name = self._hypothesis().variables[0]
        cpd = self.model.transition_cpd(name)
        if isinstance(cpd, StaticCPD):
            return self.belief
        if isinstance(cpd, TransitionCPD):  # moves by itself: no controls needed
            return np.asarray(cpd.matrix @ self.belief)
        joint = self.predict(1)
        axis = self.lowered.axis(name)
        return joint.sum(axis=tuple(i for i in range(joint.ndim) if i != axis))

    def _hypothesis(self) -> Hypothesis:
        if self.model.hypothesis is None:
            raise ValueError(f"model {self.model.name!r} declares no hypothesis (target present/absent)")
        return self.model.hypothesis

    # ---- prediction and smoothing -------------------------------------------------------

    def predict(self, k: int, controls: Sequence[Mapping[str, int | str]] | None = None) -> np.ndarray:
        """``P(X_{t+k} | e_1:t)`` over the tracked variables.

        ``controls`` gives the ``k`` future control settings; by default the last ones are
        repeated (for the static search model the result does not depend on them).
        """
        if not isinstance(k, int) or k < 0:
            raise ValueError(f"k must be a non-negative integer, got {k!r}")
        if controls is not None and len(controls) != k:
            raise ValueError(f"{len(controls)} control settings given for {k} steps")
        if k and controls is None and self._last_controls is None and self.lowered.controls:
            raise ValueError("no step taken yet: give the future controls explicitly")
        joint, known = self._joint, self._known
        for i in range(k):
            if controls is not None:
                index = self.lowered.controls_index(controls[i])
            else:
                index = self._last_controls or {}
            now = self.lowered.advance_known(known, index)
            joint = self.lowered.transition(known, now).forward(joint)
            known = now
        return joint / joint.sum()

    def smooth(self) -> list[np.ndarray]:
        """Forward-backward: ``P(X_s | e_1:t)`` over the tracked variables for ``s = 0..t``.

        Needs the filter built with ``keep_history=True``.
        """
        if not self.keep_history:
            raise ValueError("smoothing needs the filtered history: build the filter with "
                             "ExactFilter(model, keep_history=True)")
        message = np.ones(self.lowered.shape)
        smoothed = [self._filtered[-1]]
        for s in range(len(self._steps) - 1, -1, -1):
            step = self._steps[s]
            weighted = message if step.likelihood is None else message * step.likelihood
            message = step.operator.backward(weighted)
            message = message / message.max()  # scale freely: only the shape matters
            posterior = self._filtered[s] * message
            smoothed.append(posterior / posterior.sum())
        return smoothed[::-1]
