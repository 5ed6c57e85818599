"""Exact inference on declared 2-TBNs: the generic filter and the grid fast paths.

Imports nothing from ``strategies`` or the simulator (STYLE 1).
"""

from rocsafe_dbn.inference.compiled import CompiledModel, TransitionOperator
from rocsafe_dbn.inference.exact import ExactFilter
from rocsafe_dbn.inference.grid import BatchGridFilter, GridFilter
from rocsafe_dbn.inference.occupancy import BatchOccupancyFilter

__all__ = ["BatchGridFilter", "BatchOccupancyFilter", "CompiledModel", "ExactFilter", "GridFilter",
           "TransitionOperator"]
