"""Inference on declared 2-TBNs: the generic exact filter (single and batched over runs), the
grid fast paths, the filter choice, and forward sampling.

Imports nothing from ``strategies`` or the simulator.
"""

from rocsafe_dbn.inference.batch import BatchExactFilter
from rocsafe_dbn.inference.choice import FilterKind, filter_kind
from rocsafe_dbn.inference.compiled import CompiledModel, TransitionOperator
from rocsafe_dbn.inference.exact import ExactFilter
from rocsafe_dbn.inference.grid import BatchGridFilter, GridFilter
from rocsafe_dbn.inference.occupancy import BatchOccupancyFilter
from rocsafe_dbn.inference.sampling import ForwardSampler

__all__ = ["BatchExactFilter", "BatchGridFilter", "BatchOccupancyFilter", "CompiledModel", "ExactFilter",
           "FilterKind", "ForwardSampler", "GridFilter", "TransitionOperator", "filter_kind"]
