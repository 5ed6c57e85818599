"""Wald's sequential probability ratio test, the stopping rule of the search (docs/concepts/sprt.md).

- :mod:`rocsafe_dbn.sprt.wald`: thresholds, the ``posterior`` and ``likelihood`` statistics,
  decisions (:class:`SPRT`, :class:`Statistic`, :class:`Decision`).
- :mod:`rocsafe_dbn.sprt.operating`: the operating characteristic and sample size of the test on
  one cell read repeatedly, by Wald's closed forms and exactly by dynamic programming.

A leaf package: it imports nothing from the rest of ``rocsafe_dbn``.
"""

from rocsafe_dbn.sprt.operating import (
    ExactOperatingCharacteristic,
    WaldOperatingCharacteristic,
    exact_operating_characteristic,
    log_lr_steps,
    wald_average_sample_number,
    wald_operating_characteristic,
)
from rocsafe_dbn.sprt.wald import SPRT, Decision, FilterLike, PresenceThresholds, Statistic

__all__ = [
    "SPRT",
    "Decision",
    "ExactOperatingCharacteristic",
    "FilterLike",
    "PresenceThresholds",
    "Statistic",
    "WaldOperatingCharacteristic",
    "exact_operating_characteristic",
    "log_lr_steps",
    "wald_average_sample_number",
    "wald_operating_characteristic",
]
