"""Matplotlib figures of searches: TTD histograms (in readings and, for a search in seconds,
in seconds), belief traces, belief maps, and seconds against readings per strategy.

Every function returns a :class:`matplotlib.figure.Figure` (usable in notebooks) and never
shows it; :func:`save` writes one as PNG.
"""

from rocsafe_dbn.plotting.search import (
    belief_maps,
    belief_traces,
    save,
    seconds_vs_readings,
    time_histograms,
    ttd_histograms,
)

__all__ = ["belief_maps", "belief_traces", "save", "seconds_vs_readings", "time_histograms",
           "ttd_histograms"]
