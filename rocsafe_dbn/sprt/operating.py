"""Operating characteristic and sample size of the SPRT on one cell read repeatedly.

The setting is the smallest search, a single cell sampled again and again with a binary sensor:
under H1 (the target is in the cell) a reading is 1 with probability :math:`p_1 = 1 - \\text{fnr}`,
under H0 (no target) with :math:`p_0 = \\text{fpr}`. Every reading adds to the log-likelihood
ratio

.. math::

    z = \\begin{cases} a = \\log(p_1 / p_0) & \\text{reading } 1, \\\\
                       b = \\log((1 - p_1)/(1 - p_0)) & \\text{reading } 0, \\end{cases}

so after :math:`t` readings of which :math:`k` are ones the log statistic is
:math:`S_t = s_0 + k a + (t - k) b`: a random walk on a lattice, started at :math:`s_0`
(``start``). For the likelihood statistic :math:`s_0 = 0`; for the posterior statistic on a
one-cell grid the posterior log-odds are the prior log-odds plus the log-LR, so
:math:`s_0 = \\log(p_\\text{present}/(1-p_\\text{present}))`. The test stops the first time
:math:`S_t \\ge \\log A` (accept H1) or :math:`S_t \\le \\log B` (accept H0).

Readings are i.i.d. with :math:`P(\\text{reading} = 1) = p` (``p_true``), which need not be
:math:`p_0` or :math:`p_1`: the true sensor may differ from the model (docs/concepts/simulation.md).

Two computations of the same quantities are offered so users can see how far Wald's
approximations are from the truth for binary readings:

* :func:`wald_operating_characteristic` — Wald's closed forms, which ignore the overshoot of the
  thresholds;
* :func:`exact_operating_characteristic` — a dynamic programme over the lattice walk, exact up to
  a truncation mass the caller bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from rocsafe_dbn.sprt.wald import SPRT

__all__ = [
    "ExactOperatingCharacteristic",
    "WaldOperatingCharacteristic",
    "exact_operating_characteristic",
    "log_lr_steps",
    "wald_average_sample_number",
    "wald_operating_characteristic",
]

# Lattice positions that equal a threshold in exact arithmetic (fpr = fnr with thresholds at
# multiples of the step, say) land a few ulps either side of it in floating point; a decision
# that flips on rounding would make the exact answer arbitrary, so the walk stops at the
# SPRT's own stopping points (SPRT.stop_upper / stop_lower), which include a tolerance.


def _check_rate(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"sensor {name} must be a real number, got {value!r}")
    value = float(value)
    if not 0.0 < value < 1.0:
        # A rate of exactly 0 or 1 makes one reading conclusive (an infinite log-LR step); the
        # random-walk analysis below needs finite steps.
        raise ValueError(f"sensor {name} must lie strictly between 0 and 1 here, got {value!r}")
    return value


def log_lr_steps(fpr: float, fnr: float) -> tuple[float, float]:
    """Log-likelihood-ratio increments ``(a, b)`` of a reading 1 and a reading 0.

    :math:`a = \\log((1-\\text{fnr})/\\text{fpr})`, :math:`b = \\log(\\text{fnr}/(1-\\text{fpr}))`.

    Raises
    ------
    ValueError
        If a rate is outside ``(0, 1)`` or ``fpr + fnr == 1`` (then :math:`p_1 = p_0`, every
        reading has likelihood ratio 1 and the test can never stop).

    Examples
    --------
    >>> a, b = log_lr_steps(0.25, 0.25)   # p1 = 0.75, p0 = 0.25
    >>> round(a / math.log(3), 12), round(b / math.log(3), 12)
    (1.0, -1.0)
    """
    fpr = _check_rate("fpr", fpr)
    fnr = _check_rate("fnr", fnr)
    p1, p0 = 1.0 - fnr, fpr
    if math.isclose(p1, p0, rel_tol=0.0, abs_tol=1e-15):
        raise ValueError(
            f"an uninformative sensor (fpr + fnr = 1, got fpr={fpr!r}, fnr={fnr!r}) gives "
            "likelihood ratio 1 for every reading; the SPRT never stops"
        )
    return math.log(p1) - math.log(p0), math.log1p(-p1) - math.log1p(-p0)


def _check_p_true(p_true: float | None, fnr: float) -> float:
    if p_true is None:
        return 1.0 - fnr
    if isinstance(p_true, bool) or not isinstance(p_true, (int, float, np.integer, np.floating)):
        raise TypeError(f"p_true must be a real number or None, got {p_true!r}")
    p = float(p_true)
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"p_true is a probability and must lie in [0, 1], got {p_true!r}")
    return p


@dataclass(frozen=True)
class WaldOperatingCharacteristic:
    """Wald's closed-form approximations for one true reading probability.

    Attributes
    ----------
    p_true:
        :math:`P(\\text{reading} = 1)` the walk was analysed under.
    h:
        The non-zero root of :math:`p (p_1/p_0)^h + (1-p)((1-p_1)/(1-p_0))^h = 1`; ``0.0`` in the
        zero-drift limit, ``±inf`` when ``p_true`` is 0 or 1 (a deterministic walk).
    p_accept_absent:
        Wald's OC :math:`L(p)`, the probability of accepting H0.
    p_accept_present:
        :math:`1 - L(p)`.
    expected_samples:
        Wald's average sample number :math:`E[N]` (which ignores the overshoot, so it tends to
        underestimate the true mean).
    """

    p_true: float
    h: float
    p_accept_present: float
    p_accept_absent: float
    expected_samples: float


def _wald_root(p: float, a: float, b: float, mean: float) -> float:
    """The non-zero root ``h`` of :math:`g(h) = \\log(p e^{h a} + (1-p) e^{h b}) = 0`.

    :math:`g` is convex with :math:`g(0) = 0` and :math:`g'(0) = E[z]`, so the secant slope
    :math:`\\varphi(h) = g(h)/h` is increasing, equals :math:`E[z]` at 0 and has exactly one root,
    the one wanted, on the side opposite the sign of :math:`E[z]`. Working with
    :math:`\\varphi` instead of :math:`g` keeps the trivial root :math:`h = 0` out of the
    bracket.
    """
    log_p, log_q = math.log(p), math.log1p(-p)

    def phi(h: float) -> float:
        if h == 0.0:
            return mean
        return float(np.logaddexp(log_p + h * a, log_q + h * b)) / h

    direction = -1.0 if mean > 0 else 1.0
    far = direction
    # a and b have opposite signs and 0 < p < 1, so g grows linearly in |h|: doubling finds a
    # sign change within a few dozen steps for any sane sensor.
    for _ in range(200):
        if phi(far) * mean < 0:
            break
        far *= 2.0
    else:  # pragma: no cover - unreachable for finite a, b of opposite signs
        raise RuntimeError(f"could not bracket Wald's h for p={p}, a={a}, b={b}")
    lo, hi = (far, 0.0) if far < 0 else (0.0, far)
    from scipy.optimize import brentq  # type: ignore[import-untyped]  # slow import: only here

    return float(brentq(phi, lo, hi, xtol=1e-14, rtol=1e-13, maxiter=500))


def _oc_from_h(h: float, log_a: float, log_b: float) -> float:
    """:math:`L = (A^h - 1)/(A^h - B^h)` with :math:`\\log A > 0 > \\log B`, overflow-free.

    With :math:`u = h \\log A` and :math:`v = h \\log B` (opposite signs):
    for :math:`h > 0`, :math:`L = (1 - e^{-u})/(1 - e^{v-u})`; for :math:`h < 0`,
    :math:`L = e^{-v}(1 - e^{u})/(1 - e^{u - v})`. Infinite ``h`` gives the limits 1 and 0.
    """
    if h == math.inf:
        return 1.0
    if h == -math.inf:
        return 0.0
    u, v = h * log_a, h * log_b
    if h > 0:
        return math.expm1(-u) / math.expm1(v - u)
    return math.exp(-v) * math.expm1(u) / math.expm1(u - v)


def wald_operating_characteristic(
    sprt: SPRT, fpr: float, fnr: float, p_true: float | None = None, start: float = 0.0
) -> WaldOperatingCharacteristic:
    """Wald's approximate OC and ASN of the SPRT on one cell read repeatedly.

    With the thresholds taken relative to the start, :math:`\\log A' = \\log A - s_0` and
    :math:`\\log B' = \\log B - s_0`, and :math:`h \\ne 0` solving
    :math:`p\\,(p_1/p_0)^h + (1-p)\\,((1-p_1)/(1-p_0))^h = 1` (at :math:`p = p_0`, :math:`h = 1`;
    at :math:`p = p_1`, :math:`h = -1`):

    .. math::

        L(p) = P(\\text{accept } H_0) = \\frac{A'^h - 1}{A'^h - B'^h}, \\qquad
        E[N] = \\frac{L \\log B' + (1 - L) \\log A'}{E[z]},

    and in the zero-drift limit :math:`E[z] = 0` (:math:`h \\to 0`)
    :math:`L = \\log A' / (\\log A' - \\log B')`,
    :math:`E[N] = -\\log A' \\log B' / E[z^2]`. Both neglect the overshoot of the thresholds;
    with ``start = 0`` they give exactly ``alpha`` at :math:`p_0` and ``beta`` at :math:`p_1`.

    Parameters
    ----------
    sprt:
        The test (its ``statistic`` is not consulted: the walk is fixed by ``start``).
    fpr, fnr:
        The model's sensor rates, defining the log-LR steps (both in ``(0, 1)``,
        ``fpr + fnr != 1``).
    p_true:
        True probability of a reading 1, in ``[0, 1]``. ``None`` means H1 with the model's sensor,
        ``1 - fnr``; pass ``fpr`` for H0, or another value for a miscalibrated sensor.
    start:
        Initial value of the log statistic: 0 for the likelihood statistic, the prior log-odds
        for the posterior statistic. A start already at or beyond a threshold stops at once.

    Returns
    -------
    WaldOperatingCharacteristic

    Examples
    --------
    >>> oc = wald_operating_characteristic(SPRT(0.1, 0.15), fpr=0.2, fnr=0.15, p_true=0.2)
    >>> round(oc.h, 9), round(oc.p_accept_present, 9)
    (1.0, 0.1)
    """
    a, b = log_lr_steps(fpr, fnr)
    p = _check_p_true(p_true, fnr)
    start = float(start)
    if not math.isfinite(start):
        raise ValueError(f"start must be finite, got {start!r}")
    log_a, log_b = sprt.log_upper - start, sprt.log_lower - start
    if log_a <= 0.0:
        return WaldOperatingCharacteristic(p, math.nan, 1.0, 0.0, 0.0)
    if log_b >= 0.0:
        return WaldOperatingCharacteristic(p, math.nan, 0.0, 1.0, 0.0)

    mean = p * a + (1.0 - p) * b
    second = p * a * a + (1.0 - p) * b * b
    # Relative to the step size, a drift this small is zero: the general formulas divide 0 by 0.
    if abs(mean) <= 1e-12 * math.sqrt(second):
        oc = log_a / (log_a - log_b)
        asn = -log_a * log_b / second
        return WaldOperatingCharacteristic(p, 0.0, 1.0 - oc, oc, asn)
    if p in (0.0, 1.0):
        h = -math.inf if mean > 0 else math.inf
    else:
        h = _wald_root(p, a, b, mean)
    oc = _oc_from_h(h, log_a, log_b)
    asn = (oc * log_b + (1.0 - oc) * log_a) / mean
    return WaldOperatingCharacteristic(p, h, 1.0 - oc, oc, asn)


def wald_average_sample_number(
    sprt: SPRT, fpr: float, fnr: float, p_true: float | None = None, start: float = 0.0
) -> float:
    """Wald's approximate :math:`E[N]`; see :func:`wald_operating_characteristic`."""
    return wald_operating_characteristic(sprt, fpr, fnr, p_true, start).expected_samples


@dataclass(frozen=True)
class ExactOperatingCharacteristic:
    """Exact absorption probabilities and stopping-time distribution of the lattice walk.

    Attributes
    ----------
    p_true:
        :math:`P(\\text{reading} = 1)` the walk was analysed under.
    p_accept_present, p_accept_absent:
        Probabilities of stopping at the upper (H1) and lower (H0) threshold within the steps
        computed. ``p_accept_present + p_accept_absent + truncated_mass == 1`` up to rounding.
    expected_samples:
        :math:`\\sum_t t \\, P(N = t)` over the steps computed; a lower bound on :math:`E[N]`
        short by at most about ``truncated_mass * (len(sample_pmf) + E[N])``.
    sample_pmf:
        ``(T + 1,)`` float array, ``sample_pmf[t] = P(N = t)`` for ``t = 0 .. T`` (index 0 is
        non-zero only when the start is already beyond a threshold). Read-only.
    truncated_mass:
        :math:`P(N > T)`, the probability of the paths still running when the programme
        stopped (below ``tol`` unless ``max_steps`` was reached).
    """

    p_true: float
    p_accept_present: float
    p_accept_absent: float
    expected_samples: float
    sample_pmf: NDArray[np.float64] = field(repr=False)
    truncated_mass: float


def exact_operating_characteristic(
    sprt: SPRT,
    fpr: float,
    fnr: float,
    p_true: float | None = None,
    start: float = 0.0,
    *,
    tol: float = 1e-12,
    max_steps: int = 100_000,
) -> ExactOperatingCharacteristic:
    """Exact OC, expected sample number and distribution of :math:`N` by dynamic programming.

    After :math:`t` readings with :math:`k` ones the walk is at
    :math:`S = s_0 + k a + (t - k) b`, so the state is :math:`(t, k)`. Let :math:`m_t(k)` be the
    probability that the test is still running after :math:`t` readings with :math:`k` ones.
    Then :math:`m_0(0) = 1` and

    .. math::

        \\tilde m_{t+1}(k) = (1-p)\\, m_t(k) + p\\, m_t(k-1),

    after which the mass of states with :math:`S \\ge \\log A` is added to
    :math:`P(\\text{accept } H_1)` and :math:`P(N = t+1)`, that with :math:`S \\le \\log B` to
    :math:`P(\\text{accept } H_0)` and :math:`P(N = t+1)`, and both are removed
    (:math:`m_{t+1} = \\tilde m_{t+1}` on the continuation region). :math:`S` is monotone in
    :math:`k`, so the continuing states form an interval of at most
    :math:`(\\log A - \\log B)/|a - b| + 1` values of :math:`k`; only that window is stored, so
    each step costs :math:`O(1)` in :math:`t` (vectorised over the window) and the whole
    programme :math:`O(T)` times the window width (at most :math:`O(T^2)`). It stops when the
    running mass is below ``tol`` or after ``max_steps`` readings.

    Positions within 1e-9 of a threshold count as on it (``SPRT.stop_upper``/``stop_lower``, as in ``SPRT.decide``):
    lattice walks hit thresholds exactly, and rounding must not decide such ties.

    Parameters
    ----------
    sprt, fpr, fnr, p_true, start:
        As for :func:`wald_operating_characteristic`.
    tol:
        Stop once :math:`P(N > t) <` ``tol``; ``0 < tol < 1``.
    max_steps:
        Hard limit on the number of readings computed (a positive integer).

    Returns
    -------
    ExactOperatingCharacteristic

    Examples
    --------
    Symmetric sensor, thresholds at two steps: a gambler's ruin (see the tests for the algebra).

    >>> ex = exact_operating_characteristic(SPRT(0.1, 0.1), fpr=0.25, fnr=0.25)
    >>> round(ex.p_accept_present, 12), round(ex.expected_samples, 9)
    (0.9, 3.2)
    """
    a, b = log_lr_steps(fpr, fnr)
    p = _check_p_true(p_true, fnr)
    start = float(start)
    if not math.isfinite(start):
        raise ValueError(f"start must be finite, got {start!r}")
    if not 0.0 < tol < 1.0:
        raise ValueError(f"tol must lie strictly between 0 and 1, got {tol!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    upper, lower = sprt.stop_upper, sprt.stop_lower

    if start >= upper or start <= lower:
        present = 1.0 if start >= upper else 0.0
        pmf0 = np.ones(1)
        pmf0.setflags(write=False)
        return ExactOperatingCharacteristic(p, present, 1.0 - present, 0.0, pmf0, 0.0)

    pmf = [0.0]
    accept_present = accept_absent = 0.0
    # Running mass over k = k_lo .. k_lo + len(mass) - 1 after t readings.
    mass = np.ones(1)
    k_lo = 0
    t = 0
    while t < max_steps:
        t += 1
        grown = np.zeros(mass.size + 1)
        grown[:-1] += (1.0 - p) * mass  # reading 0: k unchanged
        grown[1:] += p * mass  # reading 1: k + 1
        k = np.arange(k_lo, k_lo + grown.size)
        # k a + (t - k) b evaluated as written (not accumulated) so rounding does not drift with t.
        position = start + k * a + (t - k) * b
        hit_up = position >= upper
        hit_down = position <= lower
        up, down = float(grown[hit_up].sum()), float(grown[hit_down].sum())
        accept_present += up
        accept_absent += down
        pmf.append(up + down)
        inside = np.flatnonzero(~(hit_up | hit_down))
        if inside.size == 0:
            mass = np.zeros(0)
            break
        # Monotone S(k): the continuation region is the contiguous run between the hits.
        first, last = int(inside[0]), int(inside[-1])
        mass = grown[first : last + 1]
        k_lo += first
        if mass.sum() < tol:
            break
    remaining = float(mass.sum())
    sample_pmf = np.asarray(pmf, dtype=np.float64)
    sample_pmf.setflags(write=False)
    expected = float(np.dot(np.arange(sample_pmf.size), sample_pmf))
    return ExactOperatingCharacteristic(
        p, accept_present, accept_absent, expected, sample_pmf, remaining
    )
