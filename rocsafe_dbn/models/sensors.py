"""Sensor declarations that the model builders turn into CPDs.

A :class:`BinarySensor` is the pair of rates of the source's detector; the builders put it into a
:class:`~rocsafe_dbn.models.cpds.BinarySensorCPD`, and everything downstream (filters, engine,
samplers) reads the rates from that CPD. The radiation detector's physics is in
:mod:`rocsafe_dbn.models.radiation`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocsafe_dbn._text import shown


@dataclass(frozen=True)
class SensorRates:
    """A binary detector's rates: ``fpr = P(1 | no target in the cell)``, ``fnr = P(0 | target)``.

    Any pair of probabilities: a simulated world may use a broken (uninformative) detector.
    """

    fpr: float
    fnr: float

    def __post_init__(self) -> None:
        for name in ("fpr", "fnr"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float, np.floating)) and 0.0 <= float(value) <= 1.0):
                raise ValueError(f"sensor {name} must be a probability in [0, 1], got {shown(value)}")
            object.__setattr__(self, name, float(value))


@dataclass(frozen=True)
class BinarySensor(SensorRates):
    """Rates an agent can search with: informative, ``fpr + fnr < 1``."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.fpr + self.fnr >= 1.0:
            # Then a reading of 1 is no evidence for the target (or evidence against it).
            raise ValueError(
                f"sensor with fpr={self.fpr} and fnr={self.fnr} is uninformative or inverted: "
                "fpr + fnr must be < 1"
            )
