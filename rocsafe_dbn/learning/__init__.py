"""Learning CPDs of a declared 2-TBN from data: complete-data estimates and EM.

- :func:`fit_complete`: maximum-likelihood or pseudo-count estimates from fully observed
  trajectories;
- :func:`fit_em`: EM (exact forward-backward E step) for evidence CPDs, e.g. a sensor's
  ``fpr``/``fnr`` from logged searches whose target was never seen;
- :func:`read_search_log` / :func:`write_search_log`: logged searches as CSV.

Structured CPDs keep their structure and learn their parameters.
"""

from rocsafe_dbn.learning.data import Trajectory, TrajectoryTable, read_search_log, write_search_log
from rocsafe_dbn.learning.em import EMResult, expected_counts, fit_em
from rocsafe_dbn.learning.estimate import complete_counts, estimate, fit_complete

__all__ = ["EMResult", "Trajectory", "TrajectoryTable", "complete_counts", "estimate",
           "expected_counts", "fit_complete", "fit_em", "read_search_log", "write_search_log"]
