"""Matplotlib figures of searches: TTD histograms, belief traces, belief maps.

Every function returns a :class:`matplotlib.figure.Figure` (usable in notebooks) and never
shows it; :func:`save` writes one as PNG.
"""

from rocsafe_dbn.plotting.search import belief_maps, belief_traces, save, ttd_histograms

__all__ = ["belief_maps", "belief_traces", "save", "ttd_histograms"]
