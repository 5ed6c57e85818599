"""Inference on declared 2-TBNs: the generic exact filter (single and batched over runs), the
static-target fast path, the filter choice, forward sampling, particle filtering and the most
probable explanation. Every filter speaks one of two protocols, :class:`Filter` (one run) and
:class:`BatchFilter` (many runs) (docs/concepts/filters.md).

Imports nothing from ``strategies`` or the simulator.
"""

from typing import Any

from rocsafe_dbn.inference._deprecated import moved
from rocsafe_dbn.inference.batch import BatchExactFilter
from rocsafe_dbn.inference.choice import FilterKind, filter_kind
from rocsafe_dbn.inference.exact import ExactFilter
from rocsafe_dbn.inference.lowering import LoweredModel, TransitionOperator
from rocsafe_dbn.inference.mpe import Explanation, most_probable_explanation
from rocsafe_dbn.inference.occupancy import BatchOccupancyFilter
from rocsafe_dbn.inference.particle import BatchParticleFilter, ParticleFilter, Resampling
from rocsafe_dbn.inference.protocol import BatchFilter, Filter
from rocsafe_dbn.inference.sampling import ForwardSampler
from rocsafe_dbn.inference.static_target import BatchStaticTargetFilter, StaticTargetFilter

__all__ = [
    "BatchExactFilter",
    "BatchFilter",
    "BatchOccupancyFilter",
    "BatchParticleFilter",
    "BatchStaticTargetFilter",
    "ExactFilter",
    "Explanation",
    "Filter",
    "FilterKind",
    "ForwardSampler",
    "LoweredModel",
    "ParticleFilter",
    "Resampling",
    "StaticTargetFilter",
    "TransitionOperator",
    "filter_kind",
    "most_probable_explanation",
]

# Names before this release (one more release, with a DeprecationWarning).
_OLD = {"GridFilter": ("rocsafe_dbn.inference.static_target", "StaticTargetFilter"),
        "BatchGridFilter": ("rocsafe_dbn.inference.static_target", "BatchStaticTargetFilter"),
        "CompiledModel": ("rocsafe_dbn.inference.lowering", "LoweredModel")}


def __getattr__(name: str) -> Any:
    return moved(__name__, _OLD, name)
