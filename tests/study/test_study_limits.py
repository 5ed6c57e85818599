"""A study's size is checked before its points are built, and nothing is written before then."""

from __future__ import annotations

import pytest

from rocsafe_dbn.cli import _limits
from rocsafe_dbn.simulation import config_from_dict
from rocsafe_dbn.simulation.limits import DEFAULT_LIMITS, Limits, SizeLimitError, check_size
from rocsafe_dbn.study import run_study, study_from_dict

BASE = {"grid": {"rows": 3, "cols": 3}, "run": {"runs": 4, "block_size": 2}}


def test_the_options_defaults_are_the_limits_defaults():
    assert _limits.DEFAULT_MAX_CELLS == DEFAULT_LIMITS.max_cells
    assert _limits.DEFAULT_MAX_MEMORY_GIB == DEFAULT_LIMITS.max_memory_gib
    assert _limits.DEFAULT_MAX_POINTS == DEFAULT_LIMITS.max_points


def test_too_many_points_are_refused_before_any_is_built(monkeypatch):
    import rocsafe_dbn.spec.study as spec  # where the study specification lives now

    def no_point_may_be_built(*args, **kwargs):
        raise AssertionError("a point was built")

    monkeypatch.setattr(spec, "_build", no_point_may_be_built)
    sweep = {"run": {"seed": list(range(300)), "max_steps": list(range(1, 301))}}
    with pytest.raises(ValueError, match=r"300 \(run.seed\) x 300 \(run.max_steps\) = 90000 "
                                         r"points.*--max-points"):
        study_from_dict({**BASE, "sweep": sweep})


def test_the_point_limit_can_be_raised():
    sweep = {"run": {"seed": [0, 1, 2]}}
    with pytest.raises(ValueError, match="limit of 2"):
        study_from_dict({**BASE, "sweep": sweep}, max_points=2)
    assert len(study_from_dict({**BASE, "sweep": sweep}, max_points=3).points) == 3


def test_a_point_too_large_leaves_no_store(tmp_path):
    study = study_from_dict({**BASE, "sweep": {"grid": {"rows": [3, 300]}}})
    with pytest.raises(SizeLimitError, match=r"point 2 .*--max-cells"):
        run_study(study, out=tmp_path / "out", progress=False, limits=Limits(max_cells=500))
    assert not (tmp_path / "out").exists()


def test_memory_estimate_counts_blocks_tables_and_records():
    # 10 x 10 grid, saccadic, 1 agent, 1 target, blocks of 1000 runs, 5000 runs:
    # beliefs 1000 * 101 * 8 * 4 = 3,232,000 B; tables 100 * 100 * 24 = 240,000 B;
    # records 2 * 5000 * 8 * (6 + 2 + 3 + 1) + 2 * 5000 * 1 = 970,000 B.
    config = config_from_dict({"search": {"strategy": "saccadic"}})
    estimate = check_size(config)
    assert (estimate.block, estimate.pairwise, estimate.records) == (3_232_000, 240_000, 970_000)
    with pytest.raises(SizeLimitError, match="--max-memory"):
        check_size(config, Limits(max_memory_gib=4e6 / 1024**3))
