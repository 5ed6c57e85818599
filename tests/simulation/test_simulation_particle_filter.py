"""The engine with ``[model] filter = "particle"``.

- On a static target the particle filter conditions on the target exactly (one particle is the
  exact filter), so the records equal the exact filter's, record for record.
- On a moving target it samples: with 2000 particles its mean TTD and false-negative rate agree
  with the exact filter's within 4 standard errors of the difference.
- A joint too large for the exact filter is refused with a message naming the particle filter.
"""

from __future__ import annotations

import numpy as np
import pytest

from rocsafe_dbn.inference import BatchExactFilter, FilterKind
from rocsafe_dbn.models import RandomWalk, search_model
from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_block, teams


def test_static_target_particle_records_equal_the_exact_filters():
    base = {"grid": {"rows": 3, "cols": 4}, "search": {"strategy": "saccadic", "targets": 2},
            "run": {"seed": 4}}
    exact = config_from_dict({**base, "model": {"filter": "exact"}})
    particle = config_from_dict({**base, "model": {"filter": "particle", "particles": 50}})
    team_exact, team_particle = teams(exact)[0], teams(particle)[0]
    assert build_scenario(particle).models_of(team_particle).filter is FilterKind.PARTICLE
    a, b = run_block(build_scenario(exact), team_exact, 0, 150), run_block(build_scenario(particle), team_particle, 0, 150)
    for key, value in a.arrays().items():
        other = b.arrays()[key]
        if value.dtype.kind == "f":
            np.testing.assert_allclose(value, other, rtol=1e-9, atol=1e-9, err_msg=key)
        else:
            np.testing.assert_array_equal(value, other, err_msg=key)


def test_moving_target_particle_search_agrees_with_the_exact_filter_in_distribution():
    # Enough particles that the SPRT's noisy statistic is close to the exact one: with few
    # (300 here) the test on a noisy estimate stops early more often and misses more targets.
    base = {"grid": {"rows": 3, "cols": 3},
            "world": {"motion": "random_walk", "stay": 0.8},
            "search": {"strategy": "saccadic"}, "run": {"seed": 8}}
    runs = 300
    results = {}
    for name, extra in (("exact", {"filter": "exact"}),
                        ("particle", {"filter": "particle", "particles": 2000})):
        config = config_from_dict({**base, "model": {"motion": "random_walk", "stay": 0.8, **extra}})
        results[name] = run_block(build_scenario(config), teams(config)[0], 0, runs).arrays()
    for what in ("ttd", "missed"):
        a, b = ((r["ttd"] if what == "ttd" else (r["n_found"] == 0).astype(float))
                for r in (results["exact"], results["particle"]))
        standard_error = np.sqrt(a.var(ddof=1) / runs + b.var(ddof=1) / runs)
        assert abs(a.mean() - b.mean()) < 4 * standard_error, (what, a.mean(), b.mean())


def test_a_joint_too_large_for_exact_filtering_names_the_particle_filter():
    model = search_model(30, 30, fpr=0.2, fnr=0.15, motion=RandomWalk(0.9))
    with pytest.raises(ValueError, match=r"901 states x 40000 runs.*use the particle filter"):
        BatchExactFilter(model, 40000)


def test_particles_must_be_positive():
    with pytest.raises(ValueError, match="model.particles"):
        config_from_dict({"model": {"filter": "particle", "particles": 0}})
