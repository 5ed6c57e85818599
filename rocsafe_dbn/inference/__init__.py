"""Inference on declared 2-TBNs: the generic exact filter (single and batched over runs), the
grid fast paths, the filter choice, forward sampling, particle filtering and the most
probable explanation.

Imports nothing from ``strategies`` or the simulator.
"""

from rocsafe_dbn.inference.batch import BatchExactFilter
from rocsafe_dbn.inference.choice import FilterKind, filter_kind
from rocsafe_dbn.inference.compiled import CompiledModel, TransitionOperator
from rocsafe_dbn.inference.exact import ExactFilter
from rocsafe_dbn.inference.grid import BatchGridFilter, GridFilter
from rocsafe_dbn.inference.mpe import Explanation, most_probable_explanation
from rocsafe_dbn.inference.occupancy import BatchOccupancyFilter
from rocsafe_dbn.inference.particle import BatchParticleFilter, ParticleFilter, Resampling
from rocsafe_dbn.inference.protocol import BatchFilter, Filter
from rocsafe_dbn.inference.sampling import ForwardSampler

__all__ = [
           "BatchExactFilter",
           "BatchFilter",
           "BatchGridFilter",
           "BatchOccupancyFilter",
           "BatchParticleFilter",
           "CompiledModel",
           "ExactFilter",
           "Explanation",
           "Filter",
           "FilterKind",
           "ForwardSampler",
           "GridFilter",
           "ParticleFilter",
           "Resampling",
           "TransitionOperator",
           "filter_kind",
           "most_probable_explanation",
]
