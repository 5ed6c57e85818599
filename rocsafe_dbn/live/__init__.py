"""The live search: the agent beside a real flight (docs/how-to/live-search.md).

:class:`LiveSearch` takes real readings one at a time and answers, after each, the belief in
presence, the most probable cell, the SPRT's decision and every drone's next cell, chosen by
the simulation's own filter, strategies and test; it saves to and resumes from a JSON file.
"""

from rocsafe_dbn.live.places import CellPlaces, MissionFormat
from rocsafe_dbn.live.session import (
    CHECKPOINT_EVERY,
    LiveReading,
    LiveSearch,
    LiveState,
    LiveUpdate,
)

__all__ = ["CHECKPOINT_EVERY", "CellPlaces", "LiveReading", "LiveSearch", "LiveState", "LiveUpdate", "MissionFormat"]
