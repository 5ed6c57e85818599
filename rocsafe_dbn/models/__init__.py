"""Declared discrete 2-time-slice DBNs: variables, CPDs, and builders of the search models."""

from rocsafe_dbn.models.grid import Grid

__all__ = ["Grid"]
