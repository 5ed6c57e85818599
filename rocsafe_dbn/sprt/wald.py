"""Wald's sequential probability ratio test (docs/concepts/sprt.md): thresholds, statistics, decisions.

Hypotheses: H1 "a target is present" against H0 "no target is present" (the source swaps p0 and p1
in its SPRT section, the source's errata (docs/index.md); here the statistic always weighs presence over absence).
With a type-I error bound ``alpha`` (accepting H1 when H0 holds) and a type-II error bound ``beta``
(accepting H0 when H1 holds), Wald's thresholds are

.. math::

    A = \\frac{1 - \\beta}{\\alpha}, \\qquad B = \\frac{\\beta}{1 - \\alpha},

and at every step the test accepts H1 when the statistic is ``>= A``, accepts H0 when it is
``<= B`` and otherwise asks for another reading. Everything here works on the *log* of the
statistic, so that ``log A``/``log B`` are compared with sums of log-likelihood terms and a
hypothesis of probability zero is a clean ``-inf``/``+inf`` instead of an underflow.

The inputs are the two joint log-probabilities that the filters of the DBN core expose,
``log_joint_present = log P(e_1:t, present)`` and ``log_joint_absent = log P(e_1:t, absent)``
(their ``logaddexp`` is the evidence likelihood ``log P(e_1:t)``), and the prior log-odds of
presence ``log(p_present / (1 - p_present))``. This module imports nothing from the rest of
``rocsafe_dbn``: it is a leaf that inference and simulation use.
"""

from __future__ import annotations

import enum
import math
import warnings
from dataclasses import dataclass
from numbers import Real
from typing import Any, NamedTuple, Protocol, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

# How close (log units) to a threshold a statistic must be to count as on it (see decide).
THRESHOLD_TOLERANCE = 1e-9

__all__ = [
    "SPRT",
    "THRESHOLD_TOLERANCE",
    "Decision",
    "FilterLike",
    "PresenceThresholds",
    "Statistic",
]


class Statistic(enum.Enum):
    """Which quantity the SPRT compares with its thresholds (docs/concepts/sprt.md).

    ``POSTERIOR``
        The posterior odds of presence, :math:`P(\\text{present} \\mid e) / P(\\text{absent} \\mid e)`.
        This is what the source's experiments used. Its stopping points are fixed beliefs in
        presence (see :meth:`SPRT.presence_thresholds`), whatever the prior, so its realised error
        rates depend on ``p_present``.
    ``LIKELIHOOD``
        Wald's test proper, the likelihood ratio :math:`P(e \\mid H_1) / P(e \\mid H_0)`, i.e. the
        posterior odds divided by the prior odds. Wald's error bounds hold for it whatever
        ``p_present``.
    """

    POSTERIOR = "posterior"
    LIKELIHOOD = "likelihood"


class Decision(enum.IntEnum):
    """Outcome of one SPRT step.

    An ``IntEnum`` so that batched engines can keep one decision per run in an integer array
    (``decisions == Decision.PRESENT`` works on such arrays).
    """

    CONTINUE = 0
    PRESENT = 1
    ABSENT = 2


class PresenceThresholds(NamedTuple):
    """The belief in presence, :math:`P(\\text{present} \\mid e)`, at which the test stops.

    Attributes
    ----------
    upper:
        Accept H1 once the belief in presence is ``>= upper``.
    lower:
        Accept H0 once the belief in presence is ``<= lower``.
    """

    upper: float
    lower: float


class FilterLike(Protocol):
    """What :meth:`SPRT.decide_filter` reads from a filter: the part of the inference package's
    ``Filter`` and ``BatchFilter`` protocols that the test needs (every filter of the toolkit,
    single-run or batched, has it).

    ``log_joints()`` returns ``(log P(e, present), log P(e, absent))``, floats for a single-run
    filter or ``(R,)`` arrays for a batched one; ``prior_log_odds`` is a float or ``(R,)``.
    """

    @property
    def prior_log_odds(self) -> Any: ...

    def log_joints(self) -> tuple[Any, Any]: ...


def _check_probability(name: str, value: object) -> float:
    # bool is a Real in Python; SPRT(alpha=True, ...) is a bug, not a probability.
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"SPRT {name} must be a real number, got {value!r}")
    value = float(value)
    if not 0.0 < value < 1.0:
        raise ValueError(f"SPRT {name} must lie strictly between 0 and 1, got {value!r}")
    return value


@dataclass(frozen=True)
class SPRT:
    """Wald's sequential probability ratio test of presence (H1) against absence (H0).

    Parameters
    ----------
    alpha:
        Type-I error bound, P(accept H1 | H0). ``0 < alpha < 1``.
    beta:
        Type-II error bound, P(accept H0 | H1). ``0 < beta < 1``.
    statistic:
        Which statistic is tested, see :class:`Statistic`.

    Raises
    ------
    ValueError
        If ``alpha`` or ``beta`` is outside ``(0, 1)`` or ``alpha + beta >= 1`` (then ``A <= B``
        and the continuation region ``B < statistic < A`` is empty or inverted).
    TypeError
        If ``alpha``/``beta`` is not a real number or ``statistic`` not a :class:`Statistic`.

    Examples
    --------
    >>> test = SPRT(alpha=0.1, beta=0.15)
    >>> round(test.upper, 6), round(test.lower, 6)
    (8.5, 0.166667)
    >>> test.decide(test.log_statistic(-0.05, -2.5, 0.0))
    <Decision.PRESENT: 1>
    """

    alpha: float
    beta: float
    statistic: Statistic = Statistic.POSTERIOR

    def __post_init__(self) -> None:
        alpha = _check_probability("alpha", self.alpha)
        beta = _check_probability("beta", self.beta)
        if alpha + beta >= 1.0:
            raise ValueError(
                f"SPRT needs alpha + beta < 1 (otherwise A <= B), got alpha={alpha!r}, "
                f"beta={beta!r}, alpha + beta = {alpha + beta!r}"
            )
        if not isinstance(self.statistic, Statistic):
            allowed = ", ".join(repr(s.value) for s in Statistic)
            raise TypeError(
                f"SPRT statistic must be a Statistic member (Statistic(name) with name one of "
                f"{allowed}), got {self.statistic!r}"
            )
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "beta", beta)

    # -- thresholds --------------------------------------------------------------------------

    @property
    def upper(self) -> float:
        """Wald's upper threshold :math:`A = (1 - \\beta) / \\alpha` (> 1)."""
        return (1.0 - self.beta) / self.alpha

    @property
    def lower(self) -> float:
        """Wald's lower threshold :math:`B = \\beta / (1 - \\alpha)` (< 1)."""
        return self.beta / (1.0 - self.alpha)

    @property
    def log_upper(self) -> float:
        """:math:`\\log A = \\log(1 - \\beta) - \\log \\alpha` (> 0)."""
        return math.log1p(-self.beta) - math.log(self.alpha)

    @property
    def log_lower(self) -> float:
        """:math:`\\log B = \\log \\beta - \\log(1 - \\alpha)` (< 0)."""
        return math.log(self.beta) - math.log1p(-self.alpha)

    @property
    def stop_upper(self) -> float:
        """The log-statistic at or above which the test accepts H1: ``log A`` less
        :data:`THRESHOLD_TOLERANCE` (see :meth:`decide`)."""
        return self.log_upper - THRESHOLD_TOLERANCE

    @property
    def stop_lower(self) -> float:
        """The log-statistic at or below which the test accepts H0: ``log B`` plus
        :data:`THRESHOLD_TOLERANCE`."""
        return self.log_lower + THRESHOLD_TOLERANCE

    def presence_thresholds(self, prior_log_odds: float | None = None) -> PresenceThresholds:
        """The beliefs in presence at which the test stops.

        For the posterior statistic the test stops when the odds :math:`o = P/(1-P)` of the
        belief in presence :math:`P` reach :math:`A` or :math:`B`, that is when
        :math:`P \\ge A/(1+A)` or :math:`P \\le B/(1+B)`, whatever the prior. With
        ``alpha = 0.1, beta = 0.15``: :math:`A = 0.85/0.1 = 8.5`, :math:`A/(1+A) = 8.5/9.5 =
        0.8947...`; :math:`B = 0.15/0.9 = 1/6`, :math:`B/(1+B) = 1/7 = 0.142857...` (the 0.895
        and 0.143 of the SPRT page in the docs).

        For the likelihood statistic the posterior odds are the likelihood ratio times the prior
        odds :math:`o_0`, so the test stops at :math:`P \\ge A o_0 / (1 + A o_0)` or
        :math:`P \\le B o_0/(1 + B o_0)`: the thresholds move with the prior, and
        ``prior_log_odds`` (:math:`\\log o_0`) is then required.

        Parameters
        ----------
        prior_log_odds:
            :math:`\\log(p_\\text{present} / (1 - p_\\text{present}))`. Ignored by the posterior
            statistic; required (and finite) for the likelihood statistic.

        Returns
        -------
        PresenceThresholds
            ``(upper, lower)`` probabilities, ``0 < lower < upper < 1``.

        Examples
        --------
        >>> hi, lo = SPRT(alpha=0.1, beta=0.15).presence_thresholds()
        >>> round(hi, 4), round(lo, 4)
        (0.8947, 0.1429)
        """
        shift = 0.0
        if self.statistic is Statistic.LIKELIHOOD:
            if prior_log_odds is None or not math.isfinite(prior_log_odds):
                raise ValueError(
                    "the likelihood statistic's presence thresholds depend on the prior: pass a "
                    f"finite prior_log_odds, got {prior_log_odds!r}"
                )
            shift = float(prior_log_odds)
        # P = sigmoid(log odds); written with expit-style formulas to stay exact for large odds.
        return PresenceThresholds(
            upper=_sigmoid(self.log_upper + shift), lower=_sigmoid(self.log_lower + shift)
        )

    # -- statistic ---------------------------------------------------------------------------

    @overload
    def log_statistic(
        self, log_joint_present: float, log_joint_absent: float, prior_log_odds: float | None = ...
    ) -> float: ...

    @overload
    def log_statistic(
        self,
        log_joint_present: ArrayLike,
        log_joint_absent: ArrayLike,
        prior_log_odds: ArrayLike | None = ...,
    ) -> float | NDArray[np.float64]: ...

    def log_statistic(
        self,
        log_joint_present: ArrayLike,
        log_joint_absent: ArrayLike,
        prior_log_odds: ArrayLike | None = None,
    ) -> float | NDArray[np.float64]:
        """Log of the chosen statistic from the filter's joint log-probabilities.

        With :math:`\\ell_1 = \\log P(e_{1:t}, \\text{present})`,
        :math:`\\ell_0 = \\log P(e_{1:t}, \\text{absent})` and prior presence :math:`p`:

        * posterior: :math:`\\log \\frac{P(\\text{present} \\mid e)}{P(\\text{absent} \\mid e)} =
          \\ell_1 - \\ell_0` (the evidence :math:`P(e_{1:t})` cancels);
        * likelihood: :math:`\\log \\frac{P(e \\mid H_1)}{P(e \\mid H_0)} = (\\ell_1 - \\log p) -
          (\\ell_0 - \\log(1 - p)) = (\\ell_1 - \\ell_0) - \\log\\frac{p}{1-p}`.

        Elementwise, with numpy broadcasting, so a batch of runs is one call.

        Parameters
        ----------
        log_joint_present, log_joint_absent:
            Floats or arrays of one value per run (broadcast against each other). ``-inf`` is
            allowed for one of them (evidence impossible under that hypothesis); the statistic is
            then ``+inf``/``-inf``.
        prior_log_odds:
            :math:`\\log(p/(1-p))`, float or array broadcastable to the others. Unused by the
            posterior statistic; required, and finite, by the likelihood statistic (with
            ``p`` 0 or 1 one of :math:`P(e \\mid H)` is undefined).

        Returns
        -------
        float or numpy.ndarray
            A float when every input is a scalar, otherwise a float64 array of the broadcast
            shape.

        Raises
        ------
        ValueError
            On NaN inputs, on evidence impossible under both hypotheses (both joints ``-inf``:
            the model, not the test, is at fault), or on a missing or infinite prior for the
            likelihood statistic.
        """
        present = np.asarray(log_joint_present, dtype=np.float64)
        absent = np.asarray(log_joint_absent, dtype=np.float64)
        scalar = present.ndim == 0 and absent.ndim == 0
        for name, arr in (("log_joint_present", present), ("log_joint_absent", absent)):
            if np.isnan(arr).any():
                raise ValueError(f"{name} contains NaN: {arr!r}")
            if (arr == np.inf).any():
                raise ValueError(f"{name} must be a log-probability (<= 0), got +inf: {arr!r}")
        both_impossible = np.isneginf(present) & np.isneginf(absent)
        if both_impossible.any():
            raise ValueError(
                "the evidence has probability zero under both hypotheses (log_joint_present = "
                "log_joint_absent = -inf); the sensor model cannot produce these readings"
            )
        # Posterior log-odds; inf - finite and finite - (-inf) are the right infinities.
        log_odds = present - absent
        if self.statistic is Statistic.LIKELIHOOD:
            if prior_log_odds is None:
                raise ValueError("the likelihood statistic needs prior_log_odds, got None")
            prior = np.asarray(prior_log_odds, dtype=np.float64)
            scalar = scalar and prior.ndim == 0
            if not np.isfinite(prior).all():
                raise ValueError(
                    "the likelihood statistic needs 0 < p_present < 1 (finite prior_log_odds): "
                    f"with a zero-prior hypothesis P(e | H) is undefined; got {prior!r}"
                )
            log_odds = log_odds - prior
        if scalar:
            return float(log_odds)
        return np.asarray(log_odds, dtype=np.float64)

    # -- decision ----------------------------------------------------------------------------

    @overload
    def decide(self, log_stat: float) -> Decision: ...

    @overload
    def decide(self, log_stat: ArrayLike) -> Decision | NDArray[np.int8]: ...

    def decide(self, log_stat: ArrayLike) -> Decision | NDArray[np.int8]:
        """Wald's decision for a log-statistic: PRESENT if ``>= log A``, ABSENT if ``<= log B``.

        A statistic within :data:`THRESHOLD_TOLERANCE` (1e-9, in log units) of a threshold
        counts as on it. Binary readings move the statistic on a lattice of steps, and for some
        rates and error bounds a lattice point is the threshold itself; in floating point it
        then lands a few ulps either side, and whether the test stops would be decided by
        rounding (and differ between two correct implementations of the same filter).

        Parameters
        ----------
        log_stat:
            Log of the statistic (see :meth:`log_statistic`); float or array. ``+inf`` (H0 ruled
            out by the evidence) gives PRESENT, ``-inf`` gives ABSENT.

        Returns
        -------
        Decision or numpy.ndarray
            A :class:`Decision` for a scalar (Python or 0-d numpy) input; for an array an
            ``int8`` array of the same shape holding :class:`Decision` values. The split is by
            input kind only, never by value.

        Raises
        ------
        ValueError
            If ``log_stat`` is (or contains) NaN: a NaN statistic means something upstream went
            wrong, and silently continuing would hide it.
        """
        stat = np.asarray(log_stat, dtype=np.float64)
        if np.isnan(stat).any():
            raise ValueError(f"SPRT log statistic is NaN: {log_stat!r}")
        out = np.full(stat.shape, Decision.CONTINUE, dtype=np.int8)
        # log B < 0 < log A (each further than the tolerance), so the two masks are disjoint.
        out[stat >= self.stop_upper] = Decision.PRESENT
        out[stat <= self.stop_lower] = Decision.ABSENT
        if stat.ndim == 0:
            return Decision(int(out))
        return out

    def decide_filter(self, filt: FilterLike) -> Decision | NDArray[np.int8]:
        """Decide from a filter's ``log_joints()`` and ``prior_log_odds``.

        A single-run filter gives one :class:`Decision`; a batched filter an ``int8`` array of
        one decision per run. Structural (the filter protocols), so this module need not import
        ``inference``.

        Examples
        --------
        >>> class Two:  # any object with the two members will do
        ...     prior_log_odds = 0.0
        ...     def log_joints(self):
        ...         return -0.05, -2.5
        >>> SPRT(0.1, 0.15).decide_filter(Two())
        <Decision.PRESENT: 1>
        """
        log_joints = getattr(filt, "log_joints", None)
        if callable(log_joints):
            present, absent = log_joints()
        else:  # the spelling before the filter protocols: two attributes
            warnings.warn("SPRT.decide_filter on an object without log_joints() (reading "
                          "log_joint_present and log_joint_absent) is deprecated; give it a "
                          "log_joints() method", DeprecationWarning, stacklevel=2)
            present, absent = filt.log_joint_present, filt.log_joint_absent  # type: ignore[attr-defined]
        return self.decide(self.log_statistic(present, absent, filt.prior_log_odds))


def _sigmoid(x: float) -> float:
    """:math:`1 / (1 + e^{-x})` without overflow for large ``|x|``."""
    if x >= 0:
        return 1.0 / (1.0 + math.exp(-x))
    ex = math.exp(x)
    return ex / (1.0 + ex)
