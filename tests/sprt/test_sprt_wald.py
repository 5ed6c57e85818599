"""Tests of rocsafe_dbn.sprt.wald: thresholds, statistics, decisions (docs/concepts/sprt.md)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from rocsafe_dbn.sprt import SPRT, Decision, PresenceThresholds, Statistic

DEFAULT = SPRT(alpha=0.1, beta=0.15)
LIKELIHOOD = SPRT(alpha=0.1, beta=0.15, statistic=Statistic.LIKELIHOOD)

# Valid (alpha, beta) pairs: each in (0, 1), alpha + beta < 1.
unit = st.floats(min_value=1e-6, max_value=1 - 1e-6, allow_nan=False)
valid_pairs = st.tuples(unit, unit).filter(lambda ab: ab[0] + ab[1] < 1 - 1e-9)
finite = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False)
log_prob = st.floats(min_value=-200.0, max_value=0.0, allow_nan=False)


def _logit(p: float) -> float:
    return math.log(p) - math.log1p(-p)


# -- enums and construction ---------------------------------------------------------------------


def test_enum_values_are_the_contract():
    assert Statistic("posterior") is Statistic.POSTERIOR
    assert Statistic("likelihood") is Statistic.LIKELIHOOD
    assert [int(d) for d in (Decision.CONTINUE, Decision.PRESENT, Decision.ABSENT)] == [0, 1, 2]


def test_default_statistic_is_posterior_and_test_is_frozen():
    assert DEFAULT.statistic is Statistic.POSTERIOR
    with pytest.raises(AttributeError):
        DEFAULT.alpha = 0.2  # type: ignore[misc]


@pytest.mark.parametrize(
    ("alpha", "beta", "bad"),
    [
        (0.0, 0.1, "alpha"),
        (1.0, 0.1, "alpha"),
        (-0.1, 0.1, "alpha"),
        (0.1, 0.0, "beta"),
        (0.1, 1.5, "beta"),
        (float("nan"), 0.1, "alpha"),
        (0.1, float("inf"), "beta"),
    ],
)
def test_out_of_range_rates_are_rejected_by_name(alpha, beta, bad):
    with pytest.raises(ValueError, match=bad):
        SPRT(alpha=alpha, beta=beta)


def test_alpha_plus_beta_at_least_one_is_rejected_with_the_values():
    with pytest.raises(ValueError, match=r"alpha \+ beta < 1.*0\.6.*0\.4"):
        SPRT(alpha=0.6, beta=0.4)


def test_non_numbers_and_mode_strings_are_type_errors():
    with pytest.raises(TypeError, match="alpha"):
        SPRT(alpha=True, beta=0.1)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="beta"):
        SPRT(alpha=0.1, beta="0.1")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="'posterior', 'likelihood'"):
        SPRT(alpha=0.1, beta=0.1, statistic="posterior")  # type: ignore[arg-type]


@given(ab=st.tuples(unit, unit).filter(lambda ab: ab[0] + ab[1] >= 1))
def test_any_pair_summing_to_one_or_more_is_rejected(ab):
    with pytest.raises(ValueError, match="alpha"):
        SPRT(*ab)


# -- thresholds ---------------------------------------------------------------------------------


def test_default_thresholds_by_hand():
    # A = (1 - 0.15) / 0.1 = 8.5; B = 0.15 / (1 - 0.1) = 1/6.
    assert DEFAULT.upper == pytest.approx(8.5, rel=1e-15)
    assert DEFAULT.lower == pytest.approx(1 / 6, rel=1e-15)
    assert DEFAULT.log_upper == pytest.approx(math.log(8.5), rel=1e-15)
    assert DEFAULT.log_lower == pytest.approx(-math.log(6), rel=1e-15)


def test_presence_thresholds_of_spec_section_4():
    # Posterior odds o = P / (1 - P) >= A  <=>  P >= A / (1 + A) = 8.5 / 9.5 = 17/19 = 0.894736...
    # o <= B  <=>  P <= B / (1 + B) = (1/6) / (7/6) = 1/7 = 0.142857...   (the documented 0.895, 0.143)
    hi, lo = DEFAULT.presence_thresholds()
    assert hi == pytest.approx(17 / 19, rel=1e-14)
    assert lo == pytest.approx(1 / 7, rel=1e-14)
    assert round(hi, 3) == 0.895 and round(lo, 3) == 0.143
    assert isinstance(DEFAULT.presence_thresholds(), PresenceThresholds)


def test_posterior_statistic_stops_at_those_beliefs_whatever_the_prior():
    # On the posterior statistic the decision depends on the belief in presence alone.
    for prior in (0.25, 0.5, 0.75):
        for belief, expected in (
            (0.8950, Decision.PRESENT),
            (0.8945, Decision.CONTINUE),
            (0.1430, Decision.CONTINUE),
            (0.1428, Decision.ABSENT),
        ):
            stat = DEFAULT.log_statistic(math.log(belief), math.log1p(-belief), _logit(prior))
            assert DEFAULT.decide(stat) is expected, (prior, belief)


def test_likelihood_presence_thresholds_move_with_the_prior():
    # Posterior odds = LR * prior odds; with p = 0.25 the prior odds are 1/3, so the test stops
    # at posterior odds 8.5/3 (P = 8.5/11.5) and (1/6)/3 = 1/18 (P = 1/19).
    hi, lo = LIKELIHOOD.presence_thresholds(_logit(0.25))
    assert hi == pytest.approx(8.5 / 11.5, rel=1e-13)
    assert lo == pytest.approx(1 / 19, rel=1e-13)
    with pytest.raises(ValueError, match="prior_log_odds"):
        LIKELIHOOD.presence_thresholds()
    with pytest.raises(ValueError, match="prior_log_odds"):
        LIKELIHOOD.presence_thresholds(math.inf)


@given(ab=valid_pairs)
def test_threshold_ordering(ab):
    test = SPRT(*ab)
    assert 0.0 < test.lower < 1.0 < test.upper
    assert test.log_lower < 0.0 < test.log_upper
    assert test.log_upper == pytest.approx(math.log(test.upper), rel=1e-12, abs=1e-12)
    assert test.log_lower == pytest.approx(math.log(test.lower), rel=1e-12, abs=1e-12)
    hi, lo = test.presence_thresholds()
    assert 0.0 < lo < 0.5 < hi < 1.0


# -- statistics ---------------------------------------------------------------------------------


def test_log_statistic_by_hand():
    # P(e, present) = 0.03, P(e, absent) = 0.01, p_present = 0.25:
    # posterior odds 3; likelihood ratio (0.03 / 0.25) / (0.01 / 0.75) = 0.12 / 0.01333 = 9.
    lp, la, prior = math.log(0.03), math.log(0.01), _logit(0.25)
    assert DEFAULT.log_statistic(lp, la, prior) == pytest.approx(math.log(3), rel=1e-13)
    assert LIKELIHOOD.log_statistic(lp, la, prior) == pytest.approx(math.log(9), rel=1e-13)
    assert isinstance(DEFAULT.log_statistic(lp, la, prior), float)
    # The posterior statistic does not need the prior.
    assert DEFAULT.log_statistic(lp, la) == pytest.approx(math.log(3), rel=1e-13)


def test_log_statistic_is_elementwise_on_batches():
    lp = np.log(np.array([[0.03, 0.2], [0.001, 0.5]]))
    la = np.log(np.array([[0.01, 0.1], [0.004, 0.5]]))
    prior = np.array([_logit(0.25), _logit(0.5)])  # broadcasts along the last axis
    post = DEFAULT.log_statistic(lp, la, prior)
    like = LIKELIHOOD.log_statistic(lp, la, prior)
    assert isinstance(post, np.ndarray) and post.shape == (2, 2)
    np.testing.assert_allclose(np.exp(post), [[3.0, 2.0], [0.25, 1.0]], rtol=1e-12)
    np.testing.assert_allclose(np.exp(like), [[9.0, 2.0], [0.75, 1.0]], rtol=1e-12)


def test_zero_probability_hypotheses_give_infinite_statistics():
    assert DEFAULT.log_statistic(-1.0, -math.inf, 0.0) == math.inf
    assert LIKELIHOOD.log_statistic(-math.inf, -3.0, 0.5) == -math.inf
    out = DEFAULT.log_statistic(np.array([-1.0, -np.inf, -2.0]), np.array([-np.inf, -1.0, -2.0]))
    np.testing.assert_array_equal(out, [np.inf, -np.inf, 0.0])


def test_invalid_statistic_inputs_raise():
    with pytest.raises(ValueError, match="both hypotheses"):
        DEFAULT.log_statistic(-math.inf, -math.inf, 0.0)
    with pytest.raises(ValueError, match="NaN"):
        DEFAULT.log_statistic(np.array([0.0, np.nan]), -1.0, 0.0)
    with pytest.raises(ValueError, match=r"\+inf"):
        DEFAULT.log_statistic(math.inf, -1.0, 0.0)
    with pytest.raises(ValueError, match="prior_log_odds"):
        LIKELIHOOD.log_statistic(-1.0, -2.0)
    with pytest.raises(ValueError, match="p_present"):
        # p_present = 1: the absent hypothesis has zero prior, P(e | H0) is undefined.
        LIKELIHOOD.log_statistic(-1.0, -math.inf, math.inf)


@given(
    log_lik_h1=log_prob,
    log_lik_h0=log_prob,
    p1=st.floats(min_value=1e-6, max_value=1 - 1e-6),
    p2=st.floats(min_value=1e-6, max_value=1 - 1e-6),
)
def test_likelihood_statistic_does_not_depend_on_the_prior(log_lik_h1, log_lik_h0, p1, p2):
    # Same evidence (same P(e | H1), P(e | H0)), two priors: the joints differ, the LR does not.
    def stat(p: float) -> float:
        return LIKELIHOOD.log_statistic(
            log_lik_h1 + math.log(p), log_lik_h0 + math.log1p(-p), _logit(p)
        )

    assert stat(p1) == pytest.approx(log_lik_h1 - log_lik_h0, abs=1e-9)
    assert stat(p1) == pytest.approx(stat(p2), abs=1e-9)


@given(log_lik_h1=log_prob, log_lik_h0=log_prob, p=st.floats(min_value=1e-6, max_value=1 - 1e-6))
def test_posterior_is_likelihood_plus_prior_log_odds(log_lik_h1, log_lik_h0, p):
    lp, la, prior = log_lik_h1 + math.log(p), log_lik_h0 + math.log1p(-p), _logit(p)
    post = DEFAULT.log_statistic(lp, la, prior)
    like = LIKELIHOOD.log_statistic(lp, la, prior)
    assert post == pytest.approx(like + prior, abs=1e-9)


# -- decisions ----------------------------------------------------------------------------------


def test_decide_at_and_around_the_thresholds():
    up, lo = DEFAULT.log_upper, DEFAULT.log_lower
    assert DEFAULT.decide(up) is Decision.PRESENT  # ">= A" includes A itself
    # Within 1e-9 (log units) of a threshold counts as on it; further away does not.
    assert DEFAULT.decide(np.nextafter(up, 0.0)) is Decision.PRESENT
    assert DEFAULT.decide(up - 0.9e-9) is Decision.PRESENT
    assert DEFAULT.decide(up - 1.1e-9) is Decision.CONTINUE
    assert DEFAULT.decide(lo) is Decision.ABSENT  # "<= B" includes B itself
    assert DEFAULT.decide(np.nextafter(lo, 0.0)) is Decision.ABSENT
    assert DEFAULT.decide(lo + 0.9e-9) is Decision.ABSENT
    assert DEFAULT.decide(lo + 1.1e-9) is Decision.CONTINUE
    assert DEFAULT.decide(0.0) is Decision.CONTINUE
    assert DEFAULT.decide(math.inf) is Decision.PRESENT
    assert DEFAULT.decide(-math.inf) is Decision.ABSENT
    assert DEFAULT.decide(np.float64(5.0)) is Decision.PRESENT
    assert DEFAULT.decide(np.array(-5.0)) is Decision.ABSENT  # 0-d arrays are scalars


def test_decide_on_arrays_returns_int_decisions_of_the_same_shape():
    stats = np.array([[np.inf, -np.inf, 0.0], [3.0, -3.0, 1.0]])
    out = DEFAULT.decide(stats)
    assert isinstance(out, np.ndarray) and out.shape == (2, 3) and out.dtype == np.int8
    np.testing.assert_array_equal(out, [[1, 2, 0], [1, 2, 0]])
    assert (out == Decision.PRESENT).sum() == 2
    assert DEFAULT.decide(np.zeros(0)).shape == (0,)


def test_nan_statistic_is_an_error():
    with pytest.raises(ValueError, match="NaN"):
        DEFAULT.decide(math.nan)
    with pytest.raises(ValueError, match="NaN"):
        DEFAULT.decide(np.array([0.0, np.nan]))


_RANK = {Decision.ABSENT: -1, Decision.CONTINUE: 0, Decision.PRESENT: 1}


@given(
    ab=valid_pairs,
    x=st.floats(allow_nan=False, allow_infinity=True),
    y=st.floats(allow_nan=False, allow_infinity=True),
)
def test_decide_is_monotone_in_the_statistic(ab, x, y):
    assume(x <= y)
    test = SPRT(*ab)
    assert _RANK[test.decide(x)] <= _RANK[test.decide(y)]
    # The batched call agrees with the scalar one.
    batch = test.decide(np.array([x, y]))
    assert [Decision(int(d)) for d in batch] == [test.decide(x), test.decide(y)]


def test_decide_filter_reads_the_three_attributes():
    # Single run: P(e, present) = 0.5, P(e, absent) = 0.05 -> posterior odds 10 >= 8.5.
    filt = SimpleNamespace(
        log_joint_present=math.log(0.5), log_joint_absent=math.log(0.05), prior_log_odds=0.0
    )
    assert DEFAULT.decide_filter(filt) is Decision.PRESENT
    # The same evidence under the likelihood statistic with p_present = 0.75 (prior odds 3):
    # LR = 10 / 3 < 8.5, continue.
    filt_like = SimpleNamespace(
        log_joint_present=math.log(0.5),
        log_joint_absent=math.log(0.05),
        prior_log_odds=_logit(0.75),
    )
    assert LIKELIHOOD.decide_filter(filt_like) is Decision.CONTINUE
    # Batched filter: arrays of one value per run.
    batched = SimpleNamespace(
        log_joint_present=np.log([0.5, 0.01, 0.2]),
        log_joint_absent=np.log([0.05, 0.5, 0.2]),
        prior_log_odds=np.zeros(3),
    )
    np.testing.assert_array_equal(DEFAULT.decide_filter(batched), [1, 2, 0])
