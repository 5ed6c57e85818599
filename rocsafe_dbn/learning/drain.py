"""The battery's drain learned from logged flights: closed-form maximum likelihood.

A flight log is a CSV file with the header ``sortie,leg,flight_s,hover_s,charge_s``:

- ``sortie``: an integer naming one flight from take-off to landing (a recharge starts a new
  sortie);
- ``leg``: ``0, 1, 2, ...`` within the sortie, each once. Leg ``0`` is the charge on the ground
  before take-off (its ``flight_s`` and ``hover_s`` are 0); leg ``k >= 1`` flew ``flight_s``
  seconds and hovered ``hover_s`` seconds (a flight home has ``hover_s = 0``);
- ``charge_s``: the battery's remaining charge at the end of the leg, in seconds of air time
  at the nominal drain (the unit of ``flight_time_s``).

Leg ``k`` used ``charge_s[k-1] - charge_s[k]`` over ``a = flight_s + hover_s > 0`` seconds of
air time. Under the model of :class:`~rocsafe_dbn.models.Drain` that use is normal with mean
``rate * a`` and variance ``noise^2 * a``, independently per leg, so the maximum-likelihood
estimates are closed forms (weighted least squares with weights ``1 / a``):

``rate = sum(used) / sum(a)``, ``noise^2 = mean((used - rate * a)^2 / a)``,

and the standard error of ``rate`` is ``noise / sqrt(sum(a))``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rocsafe_dbn.models.battery import ChargeCPD, Drain
from rocsafe_dbn.models.network import TwoTBN

FLIGHT_LOG_COLUMNS = ("sortie", "leg", "flight_s", "hover_s", "charge_s")


@dataclass(frozen=True)
class FlightLegs:
    """The legs of a flight log (leg 0 of each sortie is the take-off charge, not a leg).

    Attributes
    ----------
    air_s:
        ``(N,)`` seconds of air time of each leg (flight + hover).
    used_s:
        ``(N,)`` charge it used (seconds).
    sorties:
        Number of sorties.
    """

    air_s: np.ndarray
    used_s: np.ndarray
    sorties: int


@dataclass(frozen=True)
class DrainFit:
    """The fitted drain and how well the log pins it down.

    Attributes
    ----------
    drain:
        The maximum-likelihood :class:`~rocsafe_dbn.models.Drain`.
    rate_se:
        Standard error of the rate, ``noise / sqrt(sum of air time)``.
    legs, sorties, air_s:
        Legs and sorties read, and their total air time (seconds).
    """

    drain: Drain
    rate_se: float
    legs: int
    sorties: int
    air_s: float


def read_flight_log(path: str | Path) -> FlightLegs:
    """The legs of the flight log ``path`` (columns in any order; see the module docstring).

    Raises
    ------
    ValueError
        Naming the file and line of the first bad row (a missing or non-numeric field, a
        negative time, a leg 0 that flew, a later leg with no air time), or the sortie whose
        legs are not ``0..K`` each once.
    """
    path = Path(path)
    sortie, leg, flight, hover, charge = [], [], [], [], []
    with path.open(newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, [])
        missing = [c for c in FLIGHT_LOG_COLUMNS if c not in header]
        if missing:
            raise ValueError(f"{path}: missing column(s) {missing}; a flight log has "
                             f"{', '.join(FLIGHT_LOG_COLUMNS)}")
        where = [header.index(c) for c in FLIGHT_LOG_COLUMNS]
        for record in reader:
            if not record:
                continue
            line = reader.line_num
            if len(record) != len(header):
                raise ValueError(f"{path}, line {line}: {len(record)} field(s), but the header "
                                 f"names {len(header)} ({', '.join(header)})")
            try:
                s, k = (int(record[i]) for i in where[:2])
                f, h, c = (float(record[i]) for i in where[2:])
            except ValueError as error:
                raise ValueError(f"{path}, line {line}: {error}") from None
            if not all(math.isfinite(v) for v in (f, h, c)) or f < 0 or h < 0:
                raise ValueError(f"{path}, line {line}: flight_s and hover_s must be seconds "
                                 f">= 0 and charge_s a number, got {f!r}, {h!r}, {c!r}")
            if k == 0 and (f or h):
                raise ValueError(f"{path}, line {line}: leg 0 is the charge before take-off; "
                                 f"its flight_s and hover_s are 0, got {f!r}, {h!r}")
            if k > 0 and f + h <= 0:
                raise ValueError(f"{path}, line {line}: leg {k} has no air time "
                                 "(flight_s + hover_s must be > 0)")
            sortie.append(s)
            leg.append(k)
            flight.append(f)
            hover.append(h)
            charge.append(c)
    if not sortie:
        raise ValueError(f"{path}: no logged legs")
    return legs_of(np.array(sortie), np.array(leg), np.array(flight), np.array(hover),
                   np.array(charge), str(path))


def legs_of(sortie: np.ndarray, leg: np.ndarray, flight_s: np.ndarray, hover_s: np.ndarray,
            charge_s: np.ndarray, where: str = "flight log") -> FlightLegs:
    """The legs of logged rows (any order), each sortie's legs ``0..K`` once."""
    order = np.lexsort((leg, sortie))
    sortie, leg, flight_s, hover_s, charge_s = (a[order] for a in
                                                (sortie, leg, flight_s, hover_s, charge_s))
    first = np.flatnonzero(np.r_[True, sortie[1:] != sortie[:-1]])
    position = np.arange(len(sortie)) - np.repeat(first, np.diff(np.r_[first, len(sortie)]))
    bad = leg != position
    if bad.any():
        s = int(sortie[np.argmax(bad)])
        shown = leg[sortie == s][:10].tolist()
        raise ValueError(f"{where}, sortie {s}: legs must be 0..K, each once; got {shown}")
    later = position > 0
    return FlightLegs(air_s=(flight_s + hover_s)[later],
                      used_s=(np.r_[np.nan, charge_s[:-1]] - charge_s)[later],
                      sorties=len(first))


def fit_drain(legs: FlightLegs) -> DrainFit:
    """The maximum-likelihood drain of ``legs`` (closed form; see the module docstring)."""
    air, used = np.asarray(legs.air_s, dtype=float), np.asarray(legs.used_s, dtype=float)
    if len(air) < 2:
        raise ValueError(f"a drain needs at least 2 legs to estimate its rate and noise, got "
                         f"{len(air)}")
    rate = float(used.sum() / air.sum())
    if not rate > 0:
        raise ValueError(f"the logged legs use {used.sum():g} s of charge in all: the charge "
                         "must fall in flight")
    noise = float(np.sqrt(np.mean((used - rate * air) ** 2 / air)))
    return DrainFit(Drain(rate, noise), noise / math.sqrt(air.sum()), len(air), legs.sorties,
                    float(air.sum()))


def fit_drain_model(model: TwoTBN, legs: FlightLegs, learn: Sequence[str] = ("Charge",)
                    ) -> tuple[TwoTBN, DrainFit]:
    """``model`` with the drain of its battery charge CPD(s) ``learn`` fitted to ``legs``."""
    fit = fit_drain(legs)
    for name in learn:
        cpd = model.transition_cpd(name)
        if not isinstance(cpd, ChargeCPD):
            raise ValueError(f"{name!r} is not a battery charge (its CPD is {cpd.kind}); a flight "
                             "log fits the drain of a battery_charge CPD")
        model = model.with_cpd(ChargeCPD(
            cpd.variable, cpd.parents, levels=cpd.levels, flight_time_s=cpd.flight_time_s,
            flight_s=cpd.flight_s, hover_s=cpd.hover_s, depot=cpd.depot,
            rate=fit.drain.rate, noise=fit.drain.noise))
    return model, fit


def simulate_flights(drain: Drain, sorties: int, legs: int, rng: np.random.Generator,
                     flight_time_s: float = 600.0, max_leg_s: float = 60.0,
                     hover_s: float = 2.0) -> list[tuple[int, int, float, float, float]]:
    """Flight-log rows ``(sortie, leg, flight_s, hover_s, charge_s)`` of ``sorties`` sorties of
    ``legs`` legs each, flights uniform on ``(0, max_leg_s)``, from full charge, the charge
    used per leg drawn from ``drain`` (it may go below zero: the log is about the drain only)."""
    rows = []
    for s in range(sorties):
        charge = float(flight_time_s)
        rows.append((s, 0, 0.0, 0.0, charge))
        flights = rng.uniform(0.0, max_leg_s, size=legs)
        noise = rng.standard_normal(legs)
        for k in range(legs):
            air = flights[k] + hover_s
            charge -= drain.rate * air + drain.noise * math.sqrt(air) * noise[k]
            rows.append((s, k + 1, float(flights[k]), hover_s, charge))
    return rows


def write_flight_log(path: str | Path, rows: Iterable[Sequence[float]]) -> None:
    """Write ``(sortie, leg, flight_s, hover_s, charge_s)`` rows as a flight log."""
    path = Path(path)
    temporary = path.with_suffix(path.suffix + ".tmp")
    with temporary.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(FLIGHT_LOG_COLUMNS)
        for s, k, f, h, c in rows:
            writer.writerow([int(s), int(k), repr(float(f)), repr(float(h)), repr(float(c))])
    temporary.replace(path)
