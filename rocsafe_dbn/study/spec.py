"""Study files (a base configuration and a ``[sweep]``): see :mod:`rocsafe_dbn.spec.study`,
where the study specification lives. The functions here are its loaders under their older
names."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rocsafe_dbn.simulation.limits import DEFAULT_LIMITS
from rocsafe_dbn.spec.study import PROGRESS_FROM, Study, StudyPoint

DEFAULT_MAX_POINTS = DEFAULT_LIMITS.max_points

__all__ = ["PROGRESS_FROM", "Study", "StudyPoint", "load_study", "study_from_dict"]


def load_study(path: str | Path, max_points: int = DEFAULT_MAX_POINTS,
               progress: bool = False) -> Study:
    """:meth:`Study.load <rocsafe_dbn.spec.study.Study.load>`."""
    return Study.load(path, max_points=max_points, progress=progress)


def study_from_dict(data: Mapping[str, Any], max_points: int = DEFAULT_MAX_POINTS,
                    progress: bool = False) -> Study:
    """:meth:`Study.from_dict <rocsafe_dbn.spec.study.Study.from_dict>`."""
    return Study.from_dict(data, max_points=max_points, progress=progress)
