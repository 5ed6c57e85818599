"""Long runs of readings of 0 everywhere: the grid filters' running total is rebased long
before it could become subnormal, so the presence log-odds follows the closed form.

Closed form. A static target, prior ``p_present`` spread uniformly over ``n`` cells, readings
of 0 taken in turn at cell 0, 1, ..., n-1, 0, ... After ``m`` readings cell ``i`` has been read
``k_i`` times (``k_i = m // n + (i < m % n)``) and

    P(e, X = i) = (p / n) fnr^k_i (1 - fpr)^(m - k_i),    P(e, absent) = (1 - p) (1 - fpr)^m,

so the log-odds of presence is ``log(p / (1 - p)) + logsumexp_i(k_i d) - log n`` with
``d = log(fnr / (1 - fpr))``.
"""

from __future__ import annotations

import math

import numpy as np

from rocsafe_dbn.inference import BatchStaticTargetFilter, StaticTargetFilter
from rocsafe_dbn.models import search_model

P_PRESENT = 0.5


def closed_form(m: int, n: int, d: float) -> float:
    k = np.array([m // n + (i < m % n) for i in range(n)], dtype=float)
    return (math.log(P_PRESENT / (1 - P_PRESENT)) + float(np.logaddexp.reduce(k * d))
            - math.log(n))


def test_a_million_zero_readings_keep_the_log_odds_to_the_closed_form():
    # A weak sensor (d = log(0.7976 / 0.8) ~ -0.003), so the log-odds crosses -745 (where the
    # total would turn subnormal) about a fifth of the way in and ends near -1500.
    fpr, fnr, n = 0.2, 0.7976, 2
    d = math.log(fnr / (1 - fpr))
    f = StaticTargetFilter(search_model(1, n, fpr=fpr, fnr=fnr, p_present=P_PRESENT))
    worst = 0.0
    for m in range(1, 1_000_001):
        f.apply((m - 1) % n, 0, fpr, fnr)
        if m % 1000 == 0:
            got = np.subtract(*f.log_joints())
            worst = max(worst, abs(got - closed_form(m, n, d)))
    assert closed_form(1_000_000, n, d) < -1400
    assert worst < 1e-9
    assert 0.0 <= f.p_present < 1e-300


def test_the_batched_filter_follows_the_closed_form_through_the_subnormal_range():
    # A strong sensor (d = log(0.15 / 0.8) ~ -1.67) on three cells: -745 after ~1300 readings.
    fpr, fnr, n, rows = 0.2, 0.15, 3, 4
    d = math.log(fnr / (1 - fpr))
    prior = np.tile(np.r_[np.full(n, P_PRESENT / n), 1 - P_PRESENT], (rows, 1))
    f = BatchStaticTargetFilter(prior)
    everyone = np.arange(rows)
    worst = 0.0
    for m in range(1, 3001):
        f.update(everyone, np.full(rows, (m - 1) % n), np.zeros(rows, dtype=bool), fpr, fnr)
        if m % 10 == 0:
            got = np.subtract(*f.log_joints())
            # The closed form's own rounding grows with its size: compare relative to it.
            worst = max(worst, float(np.max(np.abs(got - closed_form(m, n, d))))
                        / max(1.0, abs(closed_form(m, n, d))))
    assert closed_form(3000, n, d) < -1600
    assert worst < 1e-12
    assert np.all(f.p_present() >= 0) and np.all(f.p_present() < 1e-300)
