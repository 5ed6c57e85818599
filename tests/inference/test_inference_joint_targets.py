"""The exact joint K-target model (docs/concepts/several.md) against brute force and against the
sequential method's single-target belief on the same readings.

How the two differ (derived here, asserted below). Write ``p = p_present``, ``n`` cells,
``L_c(e)`` the likelihood of the readings ``e`` if exactly one target sits in cell ``c`` and
``L_0(e)`` if no target does.

* ``K = 1``: the joint model's prior is ``p/n`` per cell and ``1 - p`` absent, the
  single-target model's prior; the likelihoods are the same, so the posteriors coincide.
* ``K = 2``: the joint prior gives "target 1 at ``c``, target 2 absent" and "target 1 absent,
  target 2 at ``c``" each ``p/n * (1 - p)``, and "no target" ``(1 - p)^2``. Hence
  (a) conditioned on exactly one target present, the joint posterior over its cell is
  ``prop. to 2 p (1 - p) / n * L_c(e)``, i.e. exactly the single-target belief conditioned on
  presence; (b) dropping the two-target terms,
  ``P_joint(some, e) >= 2 (1 - p) * P_single(present, e)`` while
  ``P_joint(none, e) = (1 - p) * P_single(absent, e)``, so the joint posterior odds that at
  least one target is present are at least ``2 / (1 - p)`` times the single-target
  posterior odds of presence, whatever the readings; in particular strictly larger.
  (c) ``sum_c P_joint(cell c holds a target | e)`` is the posterior mean number of
  targets, between ``P(N >= 1 | e)`` and ``2 P(N >= 1 | e)``.
  Nothing orders the per-cell probabilities of the two methods in general: the single
  model explains every positive reading with one target, the joint one may use two.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from rocsafe_dbn.inference import ExactFilter, StaticTargetFilter
from rocsafe_dbn.models import Grid, joint_targets_model, search_model
from rocsafe_dbn.models.builders import BinarySensor

FPR, FNR, P = 0.2, 0.15, 0.5
N = 4  # 2x2 grid; state N is ``absent``

READINGS = [
    [(0, 1), (3, 0), (1, 1), (0, 1), (2, 0)],
    [(0, 0), (1, 0), (2, 0), (3, 0)],
    [(0, 1), (1, 1), (2, 1), (3, 1), (0, 1)],
    [(2, 1)] * 6,
]


def _random_readings(seed: int, length: int) -> list[tuple[int, int]]:
    rng = np.random.default_rng(seed)
    return [(int(c), int(r)) for c, r in zip(rng.integers(0, N, length), rng.integers(0, 2, length))]


ALL_READINGS = READINGS + [_random_readings(seed, 8) for seed in range(6)]


def _brute_force(readings, fpr=FPR, fnr=FNR, p=P) -> np.ndarray:
    """Posterior over (x1, x2), written out from the sequential-draw rule:
    P(x1 = c) = p/n, P(x1 = absent) = 1 - p; given x1 = absent, x2 = c' w.p. p/n (all n cells
    free); given x1 = c, x2 = c' != c w.p. p/(n-1), x2 = c w.p. 0; x2 = absent w.p. 1 - p."""
    post = np.zeros((N + 1, N + 1))
    for x1, x2 in itertools.product(range(N + 1), repeat=2):
        p1 = 1 - p if x1 == N else p / N
        if x2 == N:
            p2 = 1 - p
        elif x1 == N:
            p2 = p / N
        else:
            p2 = 0.0 if x2 == x1 else p / (N - 1)
        weight = p1 * p2
        for cell, reading in readings:
            hit = 1 - fnr if cell in (x1, x2) else fpr
            weight *= hit if reading else 1 - hit
        post[x1, x2] = weight
    return post / post.sum()


def _joint(readings, k=2):
    f = ExactFilter(joint_targets_model(Grid.lattice(2, 2), k, BinarySensor(FPR, FNR), P))
    for cell, reading in readings:
        f.update(cell, reading)
    names = tuple(f"Target_{j + 1}" for j in range(k))
    axes = [f.tracked.index(name) for name in names]
    joint = np.transpose(f.joint, axes + [i for i in range(f.joint.ndim) if i not in axes])
    return f, joint.reshape((N + 1,) * k + (-1,)).sum(axis=-1)


def _single(readings):
    g = StaticTargetFilter(search_model(2, 2, fpr=FPR, fnr=FNR, p_present=P))
    for cell, reading in readings:
        g.update(cell, reading)
    return g


def _cell_occupied(joint2: np.ndarray) -> np.ndarray:
    """P(cell c holds a target) from the (x1, x2) posterior."""
    return np.array([joint2[c, :].sum() + joint2[:, c].sum() - joint2[c, c] for c in range(N)])


@pytest.mark.parametrize("readings", ALL_READINGS)
def test_joint_posterior_matches_brute_force(readings):
    f, joint = _joint(readings)
    expected = _brute_force(readings)
    np.testing.assert_allclose(joint, expected, rtol=0, atol=1e-12)
    # p_present of the joint model: P(at least one target) = 1 - P(both absent).
    assert f.p_present == pytest.approx(1 - expected[N, N], abs=1e-12)


def test_joint_prior_is_the_sequential_draw():
    # No readings: P(c, c') = p/n * p/(n-1) = 0.5/4 * 0.5/3 = 1/48 for c != c'; P(c, c) = 0;
    # P(c, absent) = P(absent, c) = 0.5/4 * 0.5 = 1/16; P(absent, absent) = 1/4.
    _, joint = _joint([])
    assert joint[0, 1] == pytest.approx(1 / 48)
    assert joint[2, 2] == 0
    assert joint[3, N] == pytest.approx(1 / 16)
    assert joint[N, 1] == pytest.approx(1 / 16)
    assert joint[N, N] == pytest.approx(1 / 4)


@pytest.mark.parametrize("readings", ALL_READINGS)
def test_one_target_joint_model_coincides_with_sequential_belief(readings):
    f, joint = _joint(readings, k=1)
    g = _single(readings)
    np.testing.assert_allclose(joint, g.belief, rtol=0, atol=1e-12)
    assert f.p_present == pytest.approx(g.p_present, abs=1e-12)


@pytest.mark.parametrize("readings", ALL_READINGS)
def test_two_target_joint_against_sequential_belief(readings):
    _, joint = _joint(readings)
    g = _single(readings)
    single = g.belief
    # (a) Exactly one target present: its cell's posterior equals the single belief given presence.
    one = joint[:N, N] + joint[N, :N]
    np.testing.assert_allclose(one / one.sum(), single[:N] / single[:N].sum(), rtol=0, atol=1e-12)
    # (b) Posterior odds of "at least one target" >= 2 times the single odds (docstring).
    some = 1 - joint[N, N]
    joint_odds = some / joint[N, N]
    single_odds = g.p_present / (1 - g.p_present)
    assert joint_odds >= 2 * single_odds * (1 - 1e-12)
    assert some > g.p_present
    # (c) sum of per-cell occupancy = E[N | e], between P(N >= 1) and 2 P(N >= 1).
    occupied = _cell_occupied(joint)
    assert some - 1e-12 <= occupied.sum() <= 2 * some + 1e-12
