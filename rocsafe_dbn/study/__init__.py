"""Parameter studies (docs/concepts/simulation.md): a sweep of configurations run as independent
blocks, serially, on local worker processes or on a Dask cluster, with identical results."""

from rocsafe_dbn.study.runner import PointResult, StudyResult, run_study, simulate_blocks
from rocsafe_dbn.study.spec import Study, StudyPoint, load_study, study_from_dict

__all__ = [
    "PointResult", "Study", "StudyPoint", "StudyResult", "load_study", "run_study",
    "simulate_blocks", "study_from_dict",
]
