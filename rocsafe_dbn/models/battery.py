"""The drone's remaining charge as a variable of its 2-TBN (docs/models.md, "Battery charge").

Charge is counted in seconds of air time at the nominal drain: a drone with ``flight_time_s``
of usable charge can stay in the air that long when each second of flight or hover uses one
second of charge. A :class:`Drain` says how much a second of air time really uses: on average
``rate`` seconds, with Brownian noise (the charge used over ``a`` seconds of air time is normal
with mean ``rate * a`` and standard deviation ``noise * sqrt(a)``, so independent legs add).

:func:`charge_after`, :func:`fits_with_return` and :func:`next_leg` are the rule in plain numbers
(for an engine that keeps the charge as a float); :class:`ChargeCPD` is the same rule as a CPD over discretised
charge levels, and :func:`battery_charge_model` declares the search model with it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np

from rocsafe_dbn._text import shown
from rocsafe_dbn.models.builders import RandomWalk, _check_probability, grid_search_model
from rocsafe_dbn.models.cpds import CPD, CPD_KINDS, TabularCPD, _cached, _inverse_cdf
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.sensors import BinarySensor
from rocsafe_dbn.models.variables import Role, Variable, previous

#: Slack when comparing charge with what a trip needs (seconds): float sums of distances.
_SLACK_S = 1e-9


@dataclass(frozen=True)
class Drain:
    """Charge used per second of air time (flight or hover).

    Attributes
    ----------
    rate:
        Mean seconds of charge used per second of air time (``1``: the charge is air time).
    noise:
        Standard deviation of the charge used per square root of a second of air time
        (seconds / sqrt(second)); ``0`` is a deterministic drain.
    """

    rate: float = 1.0
    noise: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"drain rate must be a positive number of seconds of charge per "
                             f"second of air time, got {shown(self.rate)}")
        if not (math.isfinite(self.noise) and self.noise >= 0):
            raise ValueError(f"drain noise must be >= 0, got {shown(self.noise)}")

    def used(self, air_s: float | np.ndarray) -> float | np.ndarray:
        """Mean charge used by ``air_s`` seconds of air time."""
        return self.rate * air_s

    def sd(self, air_s: float | np.ndarray) -> float | np.ndarray:
        """Standard deviation of the charge used by ``air_s`` seconds of air time."""
        return self.noise * np.sqrt(air_s)


def charge_after(charge_s: float, flight_s: float, hover_s: float,
                 drain: Drain | float = 1.0) -> float:
    """The mean charge left after a leg of ``flight_s`` seconds of flight and ``hover_s`` of
    hover, from ``charge_s`` (seconds of charge); ``drain`` a :class:`Drain` or its rate.

    >>> charge_after(600.0, 40.0, 2.0)
    558.0
    >>> charge_after(600.0, 40.0, 2.0, Drain(rate=1.5))
    537.0
    """
    rate = drain.rate if isinstance(drain, Drain) else Drain(float(drain)).rate
    return float(charge_s) - rate * (float(flight_s) + float(hover_s))


def fits_with_return(charge_s: float, flight_s: float, hover_s: float, return_s: float,
                     drain: Drain | float = 1.0) -> bool:
    """Whether the leg (flight there, hover) and the flight back to the depot (``return_s``
    seconds) fit in ``charge_s`` at the mean drain: the check before every leg."""
    return charge_after(charge_s, flight_s + return_s, hover_s, drain) >= -_SLACK_S


class Leg(NamedTuple):
    """What one reading costs (:func:`next_leg`)."""

    charge_s: float  #: the mean charge left after the hover
    seconds: float  #: clock time from leaving the current position to the end of the hover
    air_s: float  #: air time (flight + hover), the recharge's flights home and out included
    recharged: bool  #: whether the drone went home to recharge first


def next_leg(charge_s: float, there_s: float, hover_s: float, back_s: float, *,
             home_s: float, out_s: float, flight_time_s: float, recharge_time_s: float,
             drain: Drain | float = 1.0) -> Leg:
    """The rule of :class:`ChargeCPD` for one reading, in plain numbers.

    From ``charge_s``: the flight to the cell (``there_s``), the hover and the flight from it
    back to the depot (``back_s``) fit (:func:`fits_with_return`): fly and hover. Else fly home
    (``home_s``), recharge to ``flight_time_s`` for ``recharge_time_s``, fly out from the depot
    to the cell (``out_s``) and hover.

    >>> next_leg(100.0, 30.0, 2.0, 40.0, home_s=10.0, out_s=40.0, flight_time_s=600.0,
    ...          recharge_time_s=300.0)
    Leg(charge_s=68.0, seconds=32.0, air_s=32.0, recharged=False)
    >>> next_leg(60.0, 30.0, 2.0, 40.0, home_s=10.0, out_s=40.0, flight_time_s=600.0,
    ...          recharge_time_s=300.0)
    Leg(charge_s=558.0, seconds=352.0, air_s=52.0, recharged=True)
    """
    if fits_with_return(charge_s, there_s, hover_s, back_s, drain):
        air = float(there_s) + float(hover_s)
        return Leg(charge_after(charge_s, there_s, hover_s, drain), air, air, False)
    air = float(out_s) + float(hover_s)
    return Leg(charge_after(flight_time_s, out_s, hover_s, drain),
               float(home_s) + float(recharge_time_s) + air, float(home_s) + air, True)


def flight_seconds(grid: Grid, spacing_m: float | tuple[float, float], speed_m_s: float
                   ) -> np.ndarray:
    """``(n, n)`` seconds of straight flight between cell centres: cell-unit coordinates
    (row, column) scaled by ``spacing_m`` (a number, or ``(north_south, east_west)``) at
    ``speed_m_s``."""
    spacing = np.broadcast_to(np.asarray(spacing_m, dtype=float), (2,))
    if not (np.isfinite(spacing).all() and (spacing > 0).all()):
        raise ValueError(f"spacing_m must be positive metres, got {shown(spacing_m)}")
    if not (math.isfinite(speed_m_s) and speed_m_s > 0):
        raise ValueError(f"speed_m_s must be positive, got {shown(speed_m_s)}")
    metres = np.asarray(grid.coordinates, dtype=float) * spacing
    return np.linalg.norm(metres[:, None, :] - metres[None, :, :], axis=-1) / speed_m_s


def level_charges(levels: int, flight_time_s: float) -> np.ndarray:
    """The charge (seconds) of each level: ``level k`` is ``k / (levels - 1)`` of full."""
    return np.linspace(0.0, float(flight_time_s), levels)


def level_weights(mean: np.ndarray, sd: np.ndarray, levels: int, flight_time_s: float
                  ) -> np.ndarray:
    """``(levels, *mean.shape)``: a normal charge ``X ~ N(mean, sd^2)``, clipped to
    ``[0, flight_time_s]``, spread over the levels by linear interpolation between the two
    levels around it (so the expected charge of the levels is that of the clipped ``X``).

    Weight of level ``k`` = ``E[hat_k(clip(X))]`` with ``hat_k`` the triangle of half-width one
    level around level ``k``; each is a second difference of ``R(a) = E[(X - a)^+]``, which
    for a normal is ``(m - a) Phi(z) + s phi(z)``, ``z = (m - a) / s`` (``max(m - a, 0)`` when
    ``s = 0``). The weights of a column sum to 1 (the differences telescope).
    """
    from scipy.special import ndtr  # here: the models package does not load SciPy on import

    step = float(flight_time_s) / (levels - 1)
    mean = np.asarray(mean, dtype=float)
    sd = np.broadcast_to(np.asarray(sd, dtype=float), mean.shape)
    knots = step * np.arange(-1, levels + 1).reshape((-1,) + (1,) * mean.ndim)
    gap = mean - knots
    with np.errstate(divide="ignore", invalid="ignore"):
        z = gap / sd
        smooth = gap * ndtr(z) + sd * np.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)
    ramp = np.where(sd > 0, smooth, np.maximum(gap, 0.0))  # R(knot), knots -1 .. levels
    weights = (ramp[:-2] - 2 * ramp[1:-1] + ramp[2:]) / step
    # The end levels also take the mass beyond them (clip): level 0 everything below
    # level 1's triangle, the top level everything above the last-but-one's.
    weights[0] = 1.0 - (ramp[1] - ramp[2]) / step
    weights[-1] = (ramp[-3] - ramp[-2]) / step
    weights = np.clip(weights, 0.0, None)
    return weights / weights.sum(axis=0, keepdims=True)


@dataclass(frozen=True, eq=False)
class ChargeCPD(CPD):
    """``P(Charge_t | Charge_{t-1}, AgentLoc_{t-1}, AgentLoc_t)``: one leg's drain, or a recharge.

    Parents: ``(Charge[t-1], from, to)`` with ``from`` and ``to`` cell variables (the drone's
    cell before and after the step). Level ``i`` holds ``i / (L - 1) * flight_time_s`` seconds.
    Before the leg the drone checks, at the mean drain, that the flight ``from -> to``, the
    hover and the flight back ``to -> depot`` fit its charge (:func:`fits_with_return`); if
    they do, the leg uses ``N(rate * a, noise^2 * a)`` of charge over its air time
    ``a = flight_s[from, to] + hover_s``; if not, it flies home, recharges to full (the
    ``recharge_time_s`` on the ground use no charge) and flies the leg from the depot, so the
    charge is full less the drain over ``flight_s[depot, to] + hover_s``. The continuous charge
    is spread over the levels by :func:`level_weights`.

    Attributes
    ----------
    levels:
        ``L``, the charge's states (level ``0`` empty, ``L - 1`` full).
    flight_time_s:
        Usable charge when full (seconds).
    flight_s:
        ``(n, n)`` seconds of flight between cells (:func:`flight_seconds`).
    hover_s:
        Hover per reading (the drone's ``sample_time_s``).
    depot:
        The depot's cell.
    rate, noise:
        The :class:`Drain`.
    """

    levels: int = 2
    flight_time_s: float = 1.0
    flight_s: np.ndarray = field(default_factory=lambda: np.zeros((1, 1)))
    hover_s: float = 0.0
    depot: int = 0
    rate: float = 1.0
    noise: float = 0.0
    kind: ClassVar[str] = "battery_charge"

    def __post_init__(self) -> None:
        owner = f"battery charge CPD of {self.variable!r}"
        flights = np.array(self.flight_s, dtype=float)
        if flights.ndim != 2 or flights.shape[0] != flights.shape[1] or not len(flights):
            raise ValueError(f"{owner}: flight_s must be a square (cells x cells) table, got shape "
                             f"{flights.shape}")
        if not (np.isfinite(flights).all() and (flights >= 0).all()):
            raise ValueError(f"{owner}: flight_s must hold seconds >= 0")
        flights.setflags(write=False)
        object.__setattr__(self, "flight_s", flights)
        Drain(self.rate, self.noise)  # checks them, naming the bad one
        if not (math.isfinite(self.flight_time_s) and self.flight_time_s > 0):
            raise ValueError(f"{owner}: flight_time_s must be positive, got "
                             f"{shown(self.flight_time_s)}")
        if not (math.isfinite(self.hover_s) and self.hover_s >= 0):
            raise ValueError(f"{owner}: hover_s must be >= 0, got {shown(self.hover_s)}")
        if not (isinstance(self.depot, int | np.integer) and 0 <= self.depot < len(flights)):
            raise ValueError(f"{owner}: depot must be a cell 0..{len(flights) - 1}, got "
                             f"{shown(self.depot)}")
        object.__setattr__(self, "depot", int(self.depot))
        if not (isinstance(self.levels, int | np.integer) and self.levels >= 2):
            raise ValueError(f"{owner}: levels must be an integer >= 2, got {shown(self.levels)}")
        object.__setattr__(self, "levels", int(self.levels))
        if len(self.parents) != 3 or self.parents[0] != previous(self.variable):
            raise ValueError(f"{owner}: parents must be ({previous(self.variable)!r}, the cell "
                             f"before, the cell after), got {self.parents!r}")

    @property
    def drain(self) -> Drain:
        return Drain(self.rate, self.noise)

    def validate(self, cards: Mapping[str, int]) -> None:
        n = len(self.flight_s)
        owner = f"battery charge CPD of {self.variable!r}"
        if cards[self.variable] != self.levels:
            raise ValueError(f"{owner}: {self.levels} levels, but {self.variable!r} has "
                             f"{cards[self.variable]} states")
        for parent in self.parents[1:]:
            if cards[parent] != n:
                raise ValueError(f"{owner}: {parent!r} has {cards[parent]} states, flight_s "
                                 f"{n} cells")

    def leg(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard deviation of the charge after the step, ``(L, n, n)`` over
        ``(level before, from, to)``, before it is spread over the levels."""
        charge = level_charges(self.levels, self.flight_time_s)[:, None, None]
        flights, hover, depot, drain = self.flight_s, self.hover_s, self.depot, self.drain
        air = flights + hover  # [from, to]
        home = flights[:, depot][None, :]  # [1, to]: the way back from where the leg ends
        fits = charge - drain.used(air + home) >= -_SLACK_S
        from_depot = (flights[depot, :] + hover)[None, None, :]  # [1, 1, to]
        air = np.where(fits, air[None], from_depot)
        mean = np.where(fits, charge - drain.used(air), self.flight_time_s - drain.used(air))
        return mean, np.asarray(drain.sd(air))

    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        def build() -> np.ndarray:
            mean, sd = self.leg()
            return level_weights(mean, sd, self.levels, self.flight_time_s)

        return _cached(self, "_table", build)

    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        cumulative = _cached(self, "_cumulative", lambda: np.cumsum(self.table({}), axis=0))
        return _inverse_cdf(cumulative[(slice(None), *parents)], rng.random(size))

    def parameters(self) -> dict[str, Any]:
        return {"levels": self.levels, "flight_time_s": self.flight_time_s, "flight_s": self.flight_s.tolist(),
                "hover_s": self.hover_s, "depot": self.depot, "rate": self.rate,
                "noise": self.noise}


CPD_KINDS[ChargeCPD.kind] = ChargeCPD


def battery_charge_model(
    grid: Grid,
    sensor: BinarySensor,
    *,
    flight_time_s: float,
    spacing_m: float | tuple[float, float] = 1.0,
    speed_m_s: float = 1.0,
    sample_time_s: float = 0.0,
    levels: int = 11,
    drain: Drain | None = None,
    depot: int = 0,
    initial_charge: float = 1.0,
    gauge_sd_s: float | None = None,
    p_present: float = 0.5,
    motion: RandomWalk | None = None,
) -> TwoTBN:
    """The search model with the drone's remaining charge in its 2-TBN.

    The drone starts at its ``depot`` cell with ``initial_charge`` (a fraction of full) of
    ``flight_time_s`` seconds of usable charge (the flight time less any reserve). Each step
    it flies straight to the commanded cell at ``speed_m_s`` over cells ``spacing_m`` apart and
    hovers ``sample_time_s`` for its reading; ``Charge`` (``levels`` states, hidden) follows
    :class:`ChargeCPD` with ``drain`` (default: one second of charge per second of air time,
    no noise), recharging at the depot when the leg and the way home would not fit.
    ``gauge_sd_s`` adds a ``ChargeReading`` (evidence, the same levels): the battery's gauge,
    the true charge plus normal noise of that many seconds, read at each reading.

    The filter tracks ``Charge x TargetLoc``; the target's reading does not depend on the
    charge, so the belief over the target is that of the model without the battery.

    >>> model = battery_charge_model(Grid.lattice(2, 2), BinarySensor(0.2, 0.15),
    ...                              flight_time_s=10.0, levels=6)
    >>> model.variable("Charge").states[-1]
    'charge_10s'
    """
    drain = drain or Drain()
    if not (isinstance(levels, int) and levels >= 2):
        raise ValueError(f"levels must be an integer >= 2, got {shown(levels)}")
    _check_probability("initial_charge", initial_charge)
    if not (math.isfinite(sample_time_s) and sample_time_s >= 0):
        raise ValueError(f"sample_time_s must be >= 0, got {shown(sample_time_s)}")
    depot = grid.index(depot)
    base = grid_search_model(grid, [sensor], p_present, motion=motion, starts=[depot])
    charges = level_charges(levels, flight_time_s)
    states = tuple(f"charge_{c:g}s" for c in charges)
    if len(set(states)) != levels:
        states = tuple(f"level_{k}" for k in range(levels))
    cpd = ChargeCPD("Charge", (previous("Charge"), previous("AgentLoc"), "AgentLoc"),
                    levels=levels, flight_time_s=float(flight_time_s),
                    flight_s=flight_seconds(grid, spacing_m, speed_m_s),
                    hover_s=float(sample_time_s), depot=depot, rate=drain.rate,
                    noise=drain.noise)
    start = level_weights(np.array(initial_charge * flight_time_s), np.array(0.0), levels,
                          flight_time_s)
    variables = [*base.variables, Variable("Charge", states)]
    transition: list[CPD] = [*base.transition, cpd]
    if gauge_sd_s is not None:
        if not (math.isfinite(gauge_sd_s) and gauge_sd_s >= 0):
            raise ValueError(f"gauge_sd_s must be >= 0, got {shown(gauge_sd_s)}")
        gauge = level_weights(charges, np.full(levels, float(gauge_sd_s)), levels, flight_time_s)
        variables.append(Variable("ChargeReading", states, Role.EVIDENCE))
        transition.append(TabularCPD("ChargeReading", ("Charge",), gauge))
    return TwoTBN(tuple(variables), (*base.initial, TabularCPD("Charge", (), start)),
                  tuple(transition), base.hypothesis, base.layout, name="search-battery-charge")
