"""A radiation point-source sensor: its physics, the CPD a world model reads it through, and
its calibration to ``fpr``/``fnr``.

Physical model
--------------
A point source of strength ``s`` (uSv/s at 1 m) sits on the ground at the centre of a cell. A
drone over cell ``i`` at altitude ``h`` metres, a horizontal distance ``d`` cells from the source
(``d_m = d * cell_size_m`` metres), sees the expected dose rate

    lambda(d) = s / r^2 + b,    r^2 = d_m^2 + h^2,

with ``b`` the background (uSv/s). The altitude keeps ``r^2 >= h^2 > 0``, so the rate is finite
directly over the source. Several sources add their rates.

Noise model: Poisson counting
-----------------------------
A detector with calibration factor ``c`` (counts per uSv) integrating for ``T`` seconds records

    N ~ Poisson(mu),    mu = lambda * c * T,

and reports the measured rate ``N / (c * T)``. Counting statistics are the irreducible noise of a
gamma detector, and they are what makes the weak signals far from the source hard to tell from
the background; Gaussian relative noise would be wrong at the low counts that matter here
(it allows negative rates and is symmetric where Poisson is skewed). Dead time and energy
response are ignored.

Binary reading
--------------
The reading is 1 when the measured rate reaches the threshold: ``N / (c T) >= threshold``, that
is ``N >= k`` with the integer count threshold ``k = ceil(threshold * c * T)`` (computed with a
relative tolerance of 1e-9 so that, say, ``0.3 * 10`` gives 3 and not 4). Both
:meth:`RadiationSensor.sample` and :func:`calibrate` use this same ``k``, so they agree exactly.

Calibration, and what the binary model assumes
----------------------------------------------
For one source, ``P(reading 1 | distance d) = P(Poisson(mu(d)) >= k)``, from which:

* ``fnr = P(reading 0 | source in the sampled cell) = P(Poisson(mu(0)) <= k - 1)``, one number;
* ``fpr(d) = P(reading 1 | source d > 0 cells away)``, a function of distance, falling towards
  the background-only rate ``fpr_background = P(Poisson(b c T) >= k)`` far away (and exactly that
  when no source is present, the ``absent`` state of the world model (docs/concepts/world-model.md)).

The binary model of the world model (docs/concepts/world-model.md) has a single ``fpr`` for every cell other than the target's:
it assumes a reading away from the target does not depend on how far away the target is. The
physical sensor breaks that assumption: near the source the ``fpr`` is far above the
background's. :func:`calibrate` reports the per-distance table and the grid average
``fpr_mean`` (drone and source in distinct cells, uniformly), which is the number the binary
model can use. The spread between ``fpr_by_distance.max()`` (next to the source) and
``fpr_background`` (far away) measures how wrong that assumption is. It is small when the signal falls to the background
within one cell (cells wide compared with the altitude, a threshold well above the neighbours'
rate); it is large when the altitude is comparable with the cell size, because the neighbours
then see nearly the source's rate. With a large spread, a binary-model agent reads the frequent
1s next to the source as evidence that the source is in the cell it is over, so the source's
neighbours gain posterior mass they should not, wrong-cell conclusions become likelier, and
the grid-average ``fpr_mean`` is only a compromise (too low near the source, too high far
from it).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from rocsafe_dbn.models.cpds import CPD, CPD_KINDS
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.sensors import BinarySensor

__all__ = ["CalibratedRates", "RadiationSensor", "RadiationSensorCPD", "calibrate", "default_sensor"]


@dataclass(frozen=True)
class RadiationSensor:
    """A point-source dose-rate detector read against a threshold (Poisson counting noise).

    Attributes
    ----------
    strength:
        Source strength ``s``, uSv/s at 1 m (``>= 0``).
    background:
        Background dose rate ``b``, uSv/s (``>= 0``).
    altitude_m:
        Drone altitude ``h`` above the source's plane, metres (``> 0``).
    cell_size_m:
        Side of one grid cell, metres (``> 0``): cell-unit distances are multiplied by it.
    integration_s:
        Integration time ``T`` of one reading, seconds (``> 0``).
    counts_per_usv:
        Calibration factor ``c``, counts recorded per uSv of dose (``> 0``).
    threshold:
        Detector threshold on the measured rate, uSv/s (``>= 0``): the reading is 1 when the
        measured rate is at least this.

    Examples
    --------
    >>> sensor = RadiationSensor(strength=1.0, background=0.0, altitude_m=1.0, cell_size_m=1.0,
    ...                          integration_s=1.0, counts_per_usv=2.0, threshold=1.5)
    >>> sensor.count_threshold  # ceil(1.5 * 2 * 1)
    3
    >>> float(sensor.mean_counts(np.array([0.0, 1.0]))[1])  # (1 / (1 + 1)) * 2 * 1
    1.0
    """

    strength: float
    background: float
    altitude_m: float
    cell_size_m: float
    integration_s: float
    counts_per_usv: float
    threshold: float

    def __post_init__(self) -> None:
        for name, positive in (
            ("strength", False), ("background", False), ("altitude_m", True),
            ("cell_size_m", True), ("integration_s", True), ("counts_per_usv", True),
            ("threshold", False),
        ):
            value = getattr(self, name)
            ok = isinstance(value, (int, float, np.integer, np.floating)) and math.isfinite(float(value))
            ok = ok and (float(value) > 0.0 if positive else float(value) >= 0.0)
            if not ok:
                bound = "> 0" if positive else ">= 0"
                raise ValueError(f"radiation sensor {name} must be a finite number {bound}, got {value!r}")

    @property
    def exposure(self) -> float:
        """``c * T``: expected counts per uSv/s of dose rate over one reading."""
        return float(self.counts_per_usv) * float(self.integration_s)

    @property
    def count_threshold(self) -> int:
        """``k``: the reading is 1 exactly when the count ``N >= k``."""
        x = float(self.threshold) * self.exposure
        return max(0, math.ceil(x - 1e-9 * max(1.0, x)))

    def dose_rate(self, d2_cells: np.ndarray) -> np.ndarray:
        """Expected dose rate ``s / (d_m^2 + h^2) + b`` (uSv/s) at squared cell distances ``d2_cells``."""
        r2 = np.asarray(d2_cells, dtype=float) * float(self.cell_size_m) ** 2 + float(self.altitude_m) ** 2
        return float(self.strength) / r2 + float(self.background)

    def mean_counts(self, d2_cells: np.ndarray) -> np.ndarray:
        """Poisson mean ``mu`` of one reading at squared cell distances ``d2_cells``."""
        return self.dose_rate(d2_cells) * self.exposure

    def p_one(self, d2_cells: np.ndarray) -> np.ndarray:
        """``P(reading 1) = P(Poisson(mu) >= k)`` at squared cell distances ``d2_cells`` (one source)."""
        return _p_at_least(self.count_threshold, self.mean_counts(d2_cells))

    def counts(self, rng: np.random.Generator, sampled_cells: np.ndarray, source_cells: np.ndarray,
               grid: Grid) -> np.ndarray:
        """Simulated counts ``N``, int array of shape ``(R, A)``.

        Parameters
        ----------
        rng:
            The random stream.
        sampled_cells:
            ``(R, A)`` int flat cell indices of the drones (``R`` runs, ``A`` agents), as the
            engine's ``moves``.
        source_cells:
            ``(R, T)`` int flat cell indices of the sources of each run, as the engine's
            ``targets``; a negative index is an empty slot (no source), so ``-1`` everywhere
            gives background only.
        grid:
            The grid the indices refer to.
        """
        sampled = np.asarray(sampled_cells)
        sources = np.asarray(source_cells)
        if sampled.ndim != 2 or sources.ndim != 2 or sampled.shape[0] != sources.shape[0]:
            raise ValueError(
                "sampled_cells must be (R, A) and source_cells (R, T) with the same R, got shapes "
                f"{sampled.shape} and {sources.shape}"
            )
        n = grid.n_cells
        for name, cells, low in (("sampled_cells", sampled, 0), ("source_cells", sources, None)):
            if cells.size and not np.issubdtype(cells.dtype, np.integer):
                raise ValueError(f"{name} must be integer cell indices, got dtype {cells.dtype}")
            if cells.size and (cells.max() >= n or (low is not None and cells.min() < low)):
                raise ValueError(f"{name} holds an index outside 0..{n - 1}")
        present = sources >= 0
        xy = grid.coordinates
        diff = xy[sampled][:, :, None, :] - xy[np.where(present, sources, 0)][:, None, :, :]
        r2 = (diff**2).sum(axis=-1) * float(self.cell_size_m) ** 2 + float(self.altitude_m) ** 2
        signal = np.where(present[:, None, :], float(self.strength) / r2, 0.0).sum(axis=2)
        return rng.poisson((signal + float(self.background)) * self.exposure)

    def measured_rate(self, rng: np.random.Generator, sampled_cells: np.ndarray,
                      source_cells: np.ndarray, grid: Grid) -> np.ndarray:
        """Simulated measured dose rates ``N / (c T)`` (uSv/s), float array ``(R, A)``; see :meth:`counts`."""
        return self.counts(rng, sampled_cells, source_cells, grid) / self.exposure

    def sample(self, rng: np.random.Generator, sampled_cells: np.ndarray, source_cells: np.ndarray,
               grid: Grid) -> np.ndarray:
        """Binary readings, bool array ``(R, A)``: measured rate ``>= threshold``; see :meth:`counts`.

        Examples
        --------
        >>> grid = Grid.lattice(2, 2)
        >>> sensor = RadiationSensor(1.0, 0.0, 1.0, 1.0, 1.0, 2.0, threshold=0.0)  # k = 0
        >>> sensor.sample(np.random.default_rng(0), np.array([[0, 3]]), np.array([[-1]]), grid)
        array([[ True,  True]])
        """
        return self.counts(rng, sampled_cells, source_cells, grid) >= self.count_threshold


@dataclass(frozen=True)
class CalibratedRates:
    """The binary rates a :class:`RadiationSensor` implies on a grid (one source).

    Attributes
    ----------
    fnr:
        ``P(reading 0 | source in the sampled cell)``.
    fpr_background:
        ``P(reading 1 | no source at all)``: the far-field limit of ``fpr_by_distance``.
    distances:
        ``(D,)`` float, the distinct horizontal distances ``d > 0`` (cell units) between a sampled
        cell and a source cell that occur, ascending.
    fpr_by_distance:
        ``(D,)`` float, ``P(reading 1 | source d cells away)``.
    pair_counts:
        ``(D,)`` int, how many (sampled cell, source cell) pairs are at each distance: all ordered
        pairs of distinct cells, or, with a given source cell, the cells at each distance from it.
    fpr_per_cell:
        ``(n,)`` float. Without a source cell: for each sampled cell, the mean ``fpr`` over the
        source uniformly in one of the other cells. With a source cell: ``P(reading 1)`` over
        each cell, ``nan`` at the source cell itself.
    fpr_mean:
        ``fpr`` averaged over the pairs (sampled cell and source cell distinct, uniformly): the
        single number the binary model of the world model (docs/concepts/world-model.md) can use.
    """

    fnr: float
    fpr_background: float
    distances: np.ndarray
    fpr_by_distance: np.ndarray
    pair_counts: np.ndarray
    fpr_per_cell: np.ndarray
    fpr_mean: float

    def binary_sensor(self) -> BinarySensor:
        """``BinarySensor(fpr=fpr_mean, fnr=fnr)``; raises if the pair is uninformative (``fpr + fnr >= 1``)."""
        return BinarySensor(fpr=self.fpr_mean, fnr=self.fnr)

    def table(self, max_distance: float | None = None) -> str:
        """A plain-text table: ``P(reading 1)`` per distance (up to ``max_distance`` cells), then the summary.

        The distance-0 row is the source's own cell, ``1 - fnr``.
        """
        shown = self.distances <= (np.inf if max_distance is None else max_distance)
        lines = [f"{'distance (cells)':>16}  {'pairs':>6}  {'P(reading 1)':>12}",
                 f"{0.0:16.3f}  {'':>6}  {1.0 - self.fnr:12.4f}  (1 - fnr)"]
        lines += [f"{d:16.3f}  {c:6d}  {p:12.4f}"
                  for d, c, p in zip(self.distances[shown].tolist(), self.pair_counts[shown].tolist(),
                                     self.fpr_by_distance[shown].tolist())]
        if not shown.all():
            lines.append(f"{'...':>16}  {int(self.pair_counts[~shown].sum()):6d}  (farther pairs)")
        lines.append(f"fnr = {self.fnr:.4f}; fpr: grid mean {self.fpr_mean:.4f}, background only "
                     f"{self.fpr_background:.4f}, by distance {self.fpr_by_distance.min():.4f}.."
                     f"{self.fpr_by_distance.max():.4f}")
        return "\n".join(lines)


def _p_at_least(k: int, mu: np.ndarray) -> np.ndarray:
    """``P(Poisson(mu) >= k)``; ``pdtrc(k - 1, mu) = P(N > k - 1)``."""
    from scipy.special import pdtrc  # scipy.special only, and only when used

    mu = np.asarray(mu, dtype=float)
    if k <= 0:
        return np.ones_like(mu)
    return np.asarray(pdtrc(k - 1, mu), dtype=float)


@dataclass(frozen=True, eq=False)
class RadiationSensorCPD(CPD):
    """The radiation detector as a CPD: ``P(reading = 1 | location = a, sources)``.

    Parents: ``(location, target_1, ..., target_K)``; target states are cells ``0..n-1`` then
    ``absent``, and location state ``a`` is cell ``a``. The sources present add their dose
    rates, and ``P(reading = 1) = P(Poisson(mu) >= k)`` with ``mu`` the expected count
    (see :class:`RadiationSensor`). ``cells`` are the ``(n, 2)`` cell coordinates (cell units).
    Drawing from this CPD is drawing Poisson counts and thresholding them, in law.
    """

    sensor: RadiationSensor | None = None
    cells: np.ndarray = field(default_factory=lambda: np.zeros((1, 2)))
    kind: ClassVar[str] = "radiation_sensor"

    def __post_init__(self) -> None:
        sensor = self.sensor
        if isinstance(sensor, Mapping):
            sensor = RadiationSensor(**sensor)
        if not isinstance(sensor, RadiationSensor):
            raise ValueError(f"radiation sensor CPD of {self.variable!r} needs a RadiationSensor, "
                             f"got {sensor!r}")
        object.__setattr__(self, "sensor", sensor)
        cells = np.array(self.cells, dtype=float).reshape(-1, 2)
        cells.setflags(write=False)
        object.__setattr__(self, "cells", cells)
        if len(self.parents) < 2:
            raise ValueError(f"radiation sensor CPD of {self.variable!r} needs a location parent "
                             "and at least one source parent")

    @property
    def location(self) -> str:
        return self.parents[0]

    def validate(self, cards: Mapping[str, int]) -> None:
        owner = f"radiation sensor CPD of {self.variable!r}"
        n = len(self.cells)
        if cards[self.variable] != 2 or cards[self.location] != n:
            raise ValueError(f"{owner}: a binary reading over the {n} cells of its location")
        for target in self.parents[1:]:
            if cards[target] != n + 1:
                raise ValueError(f"{owner}: source {target!r} must have the {n} cells and 'absent'")

    def p_one(self, parents: Sequence[np.ndarray]) -> np.ndarray:
        """``P(reading = 1)`` per row given ``(location, sources...)`` states."""
        sensor = self.sensor
        assert sensor is not None
        n = len(self.cells)
        location = np.asarray(parents[0], dtype=np.int64)
        signal = np.zeros(location.shape)
        for source in parents[1:]:
            source = np.asarray(source, dtype=np.int64)
            present = source < n
            d2 = ((self.cells[location] - self.cells[np.where(present, source, 0)]) ** 2).sum(axis=-1)
            r2 = d2 * float(sensor.cell_size_m) ** 2 + float(sensor.altitude_m) ** 2
            signal += np.where(present, float(sensor.strength) / r2, 0.0)
        return _p_at_least(sensor.count_threshold, (signal + float(sensor.background)) * sensor.exposure)

    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        shape = [cards[p] for p in self.parents]
        states = [s.ravel() for s in np.indices(shape)]
        on = self.p_one(states).reshape(shape)
        return np.stack([1.0 - on, on])

    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        p = self.p_one(parents)
        return (rng.random(p.shape) < p).astype(np.int64)

    def parameters(self) -> dict[str, Any]:
        assert self.sensor is not None
        return {"sensor": dataclasses.asdict(self.sensor), "cells": self.cells.tolist()}


CPD_KINDS[RadiationSensorCPD.kind] = RadiationSensorCPD


def calibrate(sensor: RadiationSensor, grid: Grid, source_cell: int | tuple[int, int] | None = None) -> CalibratedRates:
    """The per-cell ``fpr``/``fnr`` that ``sensor`` implies on ``grid``, exactly from the Poisson CDF.

    With ``source_cell=None`` the source is uniformly in a cell other than the sampled one; with a
    source cell the rates are those of a drone over each cell with the source there. Memory is
    ``O(n^2)`` for ``n`` cells (all pairwise distances).

    Examples
    --------
    >>> sensor = RadiationSensor(strength=1.0, background=0.0, altitude_m=1.0, cell_size_m=1.0,
    ...                          integration_s=1.0, counts_per_usv=2.0, threshold=1.5)
    >>> rates = calibrate(sensor, Grid.lattice(1, 2))
    >>> round(rates.fnr, 6)  # mu = 2, k = 3: P(N <= 2) = 5 e^-2
    0.676676
    >>> round(float(rates.fpr_by_distance[0]), 6)  # mu = 1: 1 - 2.5 e^-1
    0.080301
    """
    n = grid.n_cells
    if n < 2:
        raise ValueError(f"calibration needs a grid of at least 2 cells, got {n}")
    k = sensor.count_threshold
    # Cells sit at integer (row, col), so squared distances are exact integers: group on them.
    xy = grid.coordinates.astype(np.int64)
    if source_cell is None:
        d2 = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(axis=-1)
        off = ~np.eye(n, dtype=bool)
    else:
        s = grid.index(source_cell)
        d2 = ((xy - xy[s]) ** 2).sum(axis=-1)[None, :]
        off = (np.arange(n) != s)[None, :]
    values, inverse = np.unique(d2, return_inverse=True)
    inverse = inverse.reshape(d2.shape)
    p_by_d2 = sensor.p_one(values.astype(float))
    p = p_by_d2[inverse]
    pair_counts = np.bincount(inverse[off], minlength=len(values))
    keep = values > 0
    if source_cell is None:
        per_cell = np.where(off, p, 0.0).sum(axis=1) / (n - 1)
    else:
        per_cell = np.where(off[0], p[0], np.nan)
    return CalibratedRates(
        fnr=float(1.0 - sensor.p_one(np.array(0.0))),
        fpr_background=float(_p_at_least(k, np.array(float(sensor.background) * sensor.exposure))),
        distances=np.sqrt(values[keep].astype(float)),
        fpr_by_distance=p_by_d2[keep],
        pair_counts=pair_counts[keep].astype(np.int64),
        fpr_per_cell=per_cell,
        fpr_mean=float(p[off].mean()),
    )


def default_sensor() -> RadiationSensor:
    """An illustrative sensor: a GM-tube-like detector over a moderate source.

    Source 0.05 uSv/s at 1 m (180 uSv/h); background 3e-5 uSv/s (about 0.1 uSv/h); 10 m cells
    flown at 10 m; 9000 counts per uSv (about 150 counts per minute at 1 uSv/h); 1 s readings;
    threshold 3e-4 uSv/s, so ``k = 3`` counts.
    """
    return RadiationSensor(strength=0.05, background=3e-5, altitude_m=10.0, cell_size_m=10.0,
                           integration_s=1.0, counts_per_usv=9000.0, threshold=3e-4)


def main() -> None:
    """Print the calibration of :func:`default_sensor` on a 10 x 10 grid
    (``python -m rocsafe_dbn.models.radiation``)."""
    sensor = default_sensor()
    print(sensor)
    print(f"count threshold k = {sensor.count_threshold}; mu at the source = "
          f"{float(sensor.mean_counts(np.array(0.0))):.3f}, background mu = {float(sensor.background) * sensor.exposure:.3f}")
    print(calibrate(sensor, Grid.lattice(10, 10)).table(max_distance=4.0))


if __name__ == "__main__":
    main()
