"""Imported by the job manager's fork server: compiles the search kernels once (a one-run
experiment on a 2 x 2 grid per compiled strategy), so that every job forked from it starts
with them compiled instead of loading them again (about 2 s a search job)."""

from __future__ import annotations

import contextlib


def _warm() -> None:
    from rocsafe_dbn.simulation import config_from_dict, run_experiment

    config = config_from_dict({
        "grid": {"rows": 2, "cols": 2},
        "search": {"strategy": ["random", "saccadic", "epsilon_greedy", "cost_weighted"]},
        "run": {"runs": 1, "max_steps": 50},
    })
    run_experiment(config, progress=False)


with contextlib.suppress(Exception):  # a failure here only costs the jobs the time it saves
    _warm()
