"""Tests of rocsafe_dbn.sprt.operating: Wald's closed forms and the exact DP, against simulation.

Setting: one cell read repeatedly. A reading 1 adds a = log(p1/p0) to the log-LR, a reading 0
adds b = log((1-p1)/(1-p0)), with p1 = 1 - fnr and p0 = fpr.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rocsafe_dbn.sprt import (
    SPRT,
    exact_operating_characteristic,
    log_lr_steps,
    wald_average_sample_number,
    wald_operating_characteristic,
)

LOG3 = math.log(3.0)

# Default experiment of the default experiment (docs/concepts/simulation.md).
FPR, FNR = 0.2, 0.15
P1, P0 = 1 - FNR, FPR
DEFAULT = SPRT(alpha=0.1, beta=0.15)


def simulate_sprt(
    rng: np.random.Generator,
    runs: int,
    p_true: float,
    start: float,
    log_upper: float,
    log_lower: float,
    max_steps: int = 200,
) -> tuple[np.ndarray, np.ndarray]:
    """Monte Carlo SPRTs on one cell, written independently of the code under test.

    Returns (accepted_present: bool array, samples: int array) per run.
    """
    a = math.log(P1 / P0)
    b = math.log((1 - P1) / (1 - P0))
    readings = rng.random((runs, max_steps)) < p_true
    walk = start + np.cumsum(np.where(readings, a, b), axis=1)
    up, down = walk >= log_upper, walk <= log_lower
    stopped = up | down
    # With steps of about 1.5 and thresholds about 2 from the start, P(N > 200) is ~1e-60.
    assert stopped.any(axis=1).all()
    first = stopped.argmax(axis=1)
    return up[np.arange(runs), first], first + 1


# -- known answers: the symmetric sensor is a gambler's ruin --------------------------------------
#
# fpr = fnr = 0.25: p1 = 0.75, p0 = 0.25, a = log 3, b = log(1/3) = -log 3. With alpha = beta = 0.1,
# A = 0.9/0.1 = 9 = e^{2 log 3} and B = 0.1/0.9 = 1/9 = e^{-2 log 3}: the thresholds are exactly
# two steps either side of 0. Measured in steps of log 3 and shifted by 2, the walk lives on
# {0, 1, 2, 3, 4}, starts at 2 and is absorbed at 0 (accept H0) and 4 (accept H1), stepping up
# with probability p (a reading 1) and down with q = 1 - p. Gambler's ruin: with r = q/p != 1,
#     P(hit 4 before 0 | start i) = (1 - r^i) / (1 - r^4),
# so from i = 2, P(accept H1) = (1 - r^2)/(1 - r^4) = 1/(1 + r^2).
#   Under H1, p = 3/4, r = 1/3: P(accept H1) = 1/(1 + 1/9) = 9/10   (beta' = 0.1 = beta).
#   Under H0, p = 1/4, r = 3:   P(accept H1) = 1/(1 + 9)   = 1/10  (alpha' = 0.1 = alpha).
# No overshoot is possible (the walk moves one lattice point at a time), so Wald's
# approximations are exact here.
# Duration: from the centre, two readings reach +-2 (prob p^2 + q^2 = 9/16 + 1/16 = 5/8 under
# either hypothesis) or return to the centre (prob 2pq = 3/8). So N = 2 G, G ~ Geometric(5/8):
#     P(N = 2j) = (3/8)^(j-1) (5/8),  j >= 1,   E[N] = 2 / (5/8) = 16/5 = 3.2.
# Wald's ASN agrees: E[z] = (p - q) log 3 = log 3 / 2, E[S_N] = 0.9 (2 log 3) + 0.1 (-2 log 3)
# = 1.6 log 3, E[N] = 1.6 / 0.5 = 3.2.
# Zero drift, p = 1/2: P(accept H1) = 1/2 by symmetry, E[N] = i (4 - i) = 2 * 2 = 4 (the
# symmetric ruin duration), and Wald's limit -log A log B / E[z^2] = (2 log 3)^2 / (log 3)^2 = 4.
# Start one step up (posterior statistic with p_present = 3/4, prior log-odds log 3), i = 3:
#   Under H1, P(accept H1) = (1 - r^3)/(1 - r^4) = (26/27)/(80/81) = 78/80 = 0.975.

SYM = SPRT(alpha=0.1, beta=0.1)


def test_log_lr_steps_symmetric_sensor():
    a, b = log_lr_steps(0.25, 0.25)
    assert a == pytest.approx(LOG3, rel=1e-15)
    assert b == pytest.approx(-LOG3, rel=1e-15)


@pytest.mark.parametrize(("p_true", "accept_present"), [(0.75, 0.9), (0.25, 0.1)])
def test_gamblers_ruin_absorption_and_duration(p_true, accept_present):
    exact = exact_operating_characteristic(SYM, 0.25, 0.25, p_true=p_true)
    assert exact.p_accept_present == pytest.approx(accept_present, abs=1e-12)
    assert exact.p_accept_absent == pytest.approx(1 - accept_present, abs=1e-12)
    assert exact.expected_samples == pytest.approx(3.2, abs=1e-9)
    j = np.arange(1, 11)
    np.testing.assert_allclose(exact.sample_pmf[2 * j], (3 / 8) ** (j - 1) * (5 / 8), rtol=1e-12)
    assert exact.sample_pmf[1::2].max() == 0.0 and exact.sample_pmf[0] == 0.0
    wald = wald_operating_characteristic(SYM, 0.25, 0.25, p_true=p_true)
    assert wald.p_accept_present == pytest.approx(accept_present, abs=1e-12)
    assert wald.expected_samples == pytest.approx(3.2, abs=1e-9)


def test_gamblers_ruin_zero_drift():
    exact = exact_operating_characteristic(SYM, 0.25, 0.25, p_true=0.5)
    assert exact.p_accept_present == pytest.approx(0.5, abs=1e-12)
    assert exact.expected_samples == pytest.approx(4.0, abs=1e-9)
    wald = wald_operating_characteristic(SYM, 0.25, 0.25, p_true=0.5)
    assert wald.h == 0.0
    assert wald.p_accept_present == pytest.approx(0.5, abs=1e-12)
    assert wald.expected_samples == pytest.approx(4.0, abs=1e-12)


def test_gamblers_ruin_offset_start():
    exact = exact_operating_characteristic(SYM, 0.25, 0.25, p_true=0.75, start=LOG3)
    assert exact.p_accept_present == pytest.approx(0.975, abs=1e-12)
    wald = wald_operating_characteristic(SYM, 0.25, 0.25, p_true=0.75, start=LOG3)
    assert wald.p_accept_present == pytest.approx(0.975, abs=1e-12)


# -- Wald's closed forms ------------------------------------------------------------------------


def test_wald_root_at_the_hypotheses_and_the_nominal_error_rates():
    # At p0 the root is h = 1: p0 (p1/p0) + (1-p0)(1-p1)/(1-p0) = p1 + 1 - p1 = 1; at p1, h = -1.
    # With start 0 Wald's OC then returns the nominal rates: 1 - L(p0) = (1-B)/(A-B) = alpha and
    # L(p1) = (A^-1 - 1)/(A^-1 - B^-1) = beta (substitute A = (1-beta)/alpha, B = beta/(1-alpha)).
    under_h0 = wald_operating_characteristic(DEFAULT, FPR, FNR, p_true=P0)
    under_h1 = wald_operating_characteristic(DEFAULT, FPR, FNR)  # None -> p1
    assert under_h0.h == pytest.approx(1.0, abs=1e-10)
    assert under_h1.h == pytest.approx(-1.0, abs=1e-10)
    assert under_h1.p_true == P1
    assert under_h0.p_accept_present == pytest.approx(0.1, abs=1e-10)
    assert under_h1.p_accept_absent == pytest.approx(0.15, abs=1e-10)
    assert wald_average_sample_number(DEFAULT, FPR, FNR) == under_h1.expected_samples


@settings(max_examples=60, deadline=None)
@given(p=st.floats(min_value=0.01, max_value=0.99), start=st.floats(min_value=-1.5, max_value=1.5))
def test_wald_h_solves_the_equation_and_oc_is_a_probability(p, start):
    a, b = math.log(P1 / P0), math.log((1 - P1) / (1 - P0))
    oc = wald_operating_characteristic(DEFAULT, FPR, FNR, p_true=p, start=start)
    if oc.h != 0.0:
        assert p * math.exp(oc.h * a) + (1 - p) * math.exp(oc.h * b) == pytest.approx(1, abs=1e-9)
        # the non-trivial root lies on the side opposite the drift
        assert oc.h * (p * a + (1 - p) * b) < 0
    assert 0.0 <= oc.p_accept_present <= 1.0
    assert oc.p_accept_present + oc.p_accept_absent == pytest.approx(1.0, abs=1e-12)
    assert oc.expected_samples > 0


def test_wald_is_continuous_through_zero_drift():
    a, b = log_lr_steps(FPR, FNR)
    p_star = -b / (a - b)  # E[z] = p a + (1 - p) b = 0
    at = wald_operating_characteristic(DEFAULT, FPR, FNR, p_true=p_star)
    near = wald_operating_characteristic(DEFAULT, FPR, FNR, p_true=p_star + 1e-6)
    assert at.h == 0.0
    assert near.p_accept_present == pytest.approx(at.p_accept_present, abs=1e-5)
    assert near.expected_samples == pytest.approx(at.expected_samples, rel=1e-4)


def test_deterministic_and_already_decided_walks():
    # p_true = 1: every reading adds a = log 4.25 = 1.447 < log 8.5 = 2.140 < 2a: N = 2 exactly.
    exact = exact_operating_characteristic(DEFAULT, FPR, FNR, p_true=1.0)
    assert exact.p_accept_present == 1.0 and exact.expected_samples == 2.0
    np.testing.assert_array_equal(exact.sample_pmf, [0.0, 0.0, 1.0])
    assert wald_operating_characteristic(DEFAULT, FPR, FNR, p_true=1.0).p_accept_present == 1.0
    assert wald_operating_characteristic(DEFAULT, FPR, FNR, p_true=0.0).p_accept_absent == 1.0
    # A start beyond A (prior odds 10 >= 8.5 on the posterior statistic) stops before reading.
    for result in (
        exact_operating_characteristic(DEFAULT, FPR, FNR, start=math.log(10)),
        wald_operating_characteristic(DEFAULT, FPR, FNR, start=math.log(10)),
    ):
        assert result.p_accept_present == 1.0 and result.expected_samples == 0.0


# -- the exact DP -------------------------------------------------------------------------------


def test_exact_mass_balance_and_truncation():
    full = exact_operating_characteristic(DEFAULT, FPR, FNR, p_true=0.5)
    total = full.p_accept_present + full.p_accept_absent + full.truncated_mass
    assert total == pytest.approx(1.0, abs=1e-12)
    assert full.truncated_mass < 1e-12
    assert full.sample_pmf.sum() == pytest.approx(1.0, abs=1e-11)
    assert not full.sample_pmf.flags.writeable
    short = exact_operating_characteristic(DEFAULT, FPR, FNR, p_true=0.5, max_steps=3)
    assert short.sample_pmf.size == 4
    assert short.truncated_mass > 0.1
    np.testing.assert_allclose(short.sample_pmf, full.sample_pmf[:4], rtol=1e-13)
    assert short.p_accept_present + short.p_accept_absent + short.truncated_mass == pytest.approx(
        1.0, abs=1e-12
    )


@pytest.mark.parametrize("p_true", [P0, 0.5, P1])
def test_exact_satisfies_walds_identity_with_bounded_overshoot(p_true):
    # Wald's identity E[S_N] = E[z] E[N] (start 0). The walk stops at the first crossing, so it
    # overshoots by less than one step: S_N in [log A, log A + a) or (log B + b, log B]. Hence
    #   P_H1 log A + P_H0 (log B + b) <= E[z] E[N] <= P_H1 (log A + a) + P_H0 log B.
    a, b = log_lr_steps(FPR, FNR)
    exact = exact_operating_characteristic(DEFAULT, FPR, FNR, p_true=p_true)
    mean_z = p_true * a + (1 - p_true) * b
    s_n = mean_z * exact.expected_samples
    up, down = exact.p_accept_present, exact.p_accept_absent
    assert up * DEFAULT.log_upper + down * (DEFAULT.log_lower + b) - 1e-9 <= s_n
    assert s_n <= up * (DEFAULT.log_upper + a) + down * DEFAULT.log_lower + 1e-9


@settings(max_examples=25, deadline=None)
@given(p=st.floats(min_value=0.0, max_value=0.98), dp=st.floats(min_value=0.01, max_value=0.5))
def test_exact_oc_is_increasing_in_the_reading_probability(p, dp):
    # More ones means a walk that is stochastically higher at every step (couple the readings on
    # one uniform), so it can only reach A more often.
    lo = exact_operating_characteristic(DEFAULT, FPR, FNR, p_true=p)
    hi = exact_operating_characteristic(DEFAULT, FPR, FNR, p_true=min(p + dp, 1.0))
    assert hi.p_accept_present >= lo.p_accept_present - 1e-12


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"fpr": 0.0, "fnr": 0.1}, "fpr"),
        ({"fpr": 0.2, "fnr": 1.0}, "fnr"),
        ({"fpr": 0.4, "fnr": 0.6}, "uninformative"),
        ({"fpr": 0.2, "fnr": 0.15, "p_true": 1.2}, "p_true"),
        ({"fpr": 0.2, "fnr": 0.15, "start": math.inf}, "start"),
    ],
)
def test_bad_inputs_are_rejected_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        exact_operating_characteristic(DEFAULT, **kwargs)
    with pytest.raises(ValueError, match=match):
        wald_operating_characteristic(DEFAULT, **kwargs)


def test_bad_dp_controls_are_rejected():
    with pytest.raises(ValueError, match="tol"):
        exact_operating_characteristic(DEFAULT, FPR, FNR, tol=0.0)
    with pytest.raises(ValueError, match="max_steps"):
        exact_operating_characteristic(DEFAULT, FPR, FNR, max_steps=0)


# -- against simulation -------------------------------------------------------------------------

RUNS = 20_000


@pytest.mark.parametrize(
    ("label", "p_true", "start", "seed"),
    [
        ("H1, likelihood", P1, 0.0, 11),
        ("H0, likelihood", P0, 0.0, 12),
        # posterior statistic with p_present = 0.25 starts at the prior log-odds log(1/3)
        ("H1, posterior p=0.25", P1, math.log(1 / 3), 13),
        # a miscalibrated true sensor (true fpr 0.4 read as 0.2 by the model), target absent
        ("H0, true fpr 0.4", 0.4, 0.0, 14),
    ],
)
def test_exact_matches_monte_carlo_within_four_standard_errors(label, p_true, start, seed):
    rng = np.random.default_rng(seed)
    present, samples = simulate_sprt(rng, RUNS, p_true, start, DEFAULT.log_upper, DEFAULT.log_lower)
    exact = exact_operating_characteristic(DEFAULT, FPR, FNR, p_true=p_true, start=start)

    p_hat = present.mean()
    se_p = math.sqrt(exact.p_accept_present * (1 - exact.p_accept_present) / RUNS)
    assert abs(p_hat - exact.p_accept_present) <= 4 * se_p, label

    se_n = samples.std(ddof=1) / math.sqrt(RUNS)
    assert abs(samples.mean() - exact.expected_samples) <= 4 * se_n, label

    # The whole distribution of N: every P(N = t) with a visible share, within 4 binomial SEs.
    counts = np.bincount(samples, minlength=exact.sample_pmf.size)[: exact.sample_pmf.size]
    visible = exact.sample_pmf > 0.01
    pmf = exact.sample_pmf[visible]
    se = np.sqrt(pmf * (1 - pmf) / RUNS)
    assert np.all(np.abs(counts[visible] / RUNS - pmf) <= 4 * se), label


def test_walds_inequalities_and_how_far_the_approximations_are():
    # Wald's inequalities for the true error rates of the test started at 0:
    #   alpha' = P(accept H1 | H0) <= 1/A = alpha / (1 - beta) = 0.1/0.85 = 0.1176
    #   beta'  = P(accept H0 | H1) <= B   = beta / (1 - alpha) = 0.15/0.9 = 0.1667
    #   alpha' + beta' <= alpha + beta = 0.25
    under_h0 = exact_operating_characteristic(DEFAULT, FPR, FNR, p_true=P0)
    under_h1 = exact_operating_characteristic(DEFAULT, FPR, FNR, p_true=P1)
    alpha_true, beta_true = under_h0.p_accept_present, under_h1.p_accept_absent
    assert alpha_true <= 0.1 / 0.85
    assert beta_true <= 0.15 / 0.9
    assert alpha_true + beta_true <= 0.25

    # The same bounds hold for the simulated rates, within their sampling error.
    rng = np.random.default_rng(21)
    sim_h0, n_h0 = simulate_sprt(rng, RUNS, P0, 0.0, DEFAULT.log_upper, DEFAULT.log_lower)
    sim_h1, n_h1 = simulate_sprt(rng, RUNS, P1, 0.0, DEFAULT.log_upper, DEFAULT.log_lower)
    assert sim_h0.mean() <= 0.1 / 0.85 + 4 * math.sqrt(0.1 / 0.85 / RUNS)
    assert (1 - sim_h1.mean()) <= 0.15 / 0.9 + 4 * math.sqrt(0.15 / 0.9 / RUNS)

    # How far Wald is from the truth on the default sensor. Wald neglects the overshoot, which
    # for binary readings is a large share of the thresholds (steps a = 1.45, b = -1.67 against
    # log A = 2.14, log B = -1.79), so its error rates are the nominal 0.1 / 0.15 while the exact
    # ones are about 0.055 / 0.066, and its ASNs (1.33 / 1.58) miss about one reading of the
    # exact 2.46 / 2.54. Stated tolerance: error probabilities within 0.1 of the exact ones and
    # on the conservative side; ASN below the exact value by at most one step's worth,
    # max(|a|, |b|) / |E[z]| readings (the overshoot is less than one step, Wald's identity).
    a, b = log_lr_steps(FPR, FNR)
    for p_true, exact, wald_error, exact_error in (
        (P0, under_h0, "p_accept_present", alpha_true),
        (P1, under_h1, "p_accept_absent", beta_true),
    ):
        wald = wald_operating_characteristic(DEFAULT, FPR, FNR, p_true=p_true)
        assert exact_error <= getattr(wald, wald_error) <= exact_error + 0.1
        mean_z = abs(p_true * a + (1 - p_true) * b)
        assert 0 <= exact.expected_samples - wald.expected_samples <= max(abs(a), abs(b)) / mean_z
    # and the simulated means confirm the exact ones rather than Wald's
    assert abs(n_h0.mean() - under_h0.expected_samples) <= 4 * n_h0.std(ddof=1) / math.sqrt(RUNS)
    assert abs(n_h1.mean() - under_h1.expected_samples) <= 4 * n_h1.std(ddof=1) / math.sqrt(RUNS)


def test_exact_ties_on_the_lattice_count_as_reaching_the_threshold():
    # fpr = fnr = 0.3: a = log(0.7/0.3) = log(7/3), b = -log(7/3). With alpha = beta = 0.3,
    # A = 0.7/0.3 = 7/3 and B = 3/7: the thresholds are exactly one step away, so ">= A" / "<= B"
    # stop after the first reading: P(accept H1) = P(reading 1) and N = 1 surely. In floating
    # point log A exceeds a by one ulp and log B lies one ulp below b; the DP's tie tolerance
    # keeps rounding from turning this one-reading test into a longer one.
    test = SPRT(alpha=0.3, beta=0.3)
    a, b = log_lr_steps(0.3, 0.3)
    assert abs(a - test.log_upper) < 1e-15 and abs(b - test.log_lower) < 1e-15
    for p_true in (0.7, 0.3, 0.5):
        exact = exact_operating_characteristic(test, 0.3, 0.3, p_true=p_true)
        assert exact.p_accept_present == pytest.approx(p_true, abs=1e-15)
        np.testing.assert_array_equal(exact.sample_pmf, [0.0, 1.0])
        assert exact.expected_samples == 1.0
