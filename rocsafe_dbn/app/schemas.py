"""Request bodies of the JSON API, as typed schemas.

Every model forbids unknown keys and converts no types (``"5"`` is not a number), so a
misspelt or mistyped field is a 422 naming it. A drone object and a search configuration are
the toolkit's own specifications (:mod:`rocsafe_dbn.spec`: the keys of a ``[[drone]]`` table
and of a ``simulate`` configuration file), so the OpenAPI document describes them and they are
checked here as a file would be. Whether the rest makes sense (a valid polygon, a depot near
the waypoints) is then decided by the toolkit itself, whose ``ValueError`` messages the server
passes on with the field that caused them.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_serializer, model_validator

from rocsafe_dbn.spec import DroneTable, ExperimentSpec
from rocsafe_dbn.spec.experiment import MODEL_BUILDER_KEYS

__all__ = [
    "MAX_DRONES",
    "MAX_SEED",
    "DroneBody",
    "DroneFileBody",
    "GridBody",
    "InputError",
    "PlanBody",
    "ReplanBody",
    "SceneBody",
    "SearchBody",
]

# Finite numbers only (JSON parsers accept NaN and Infinity; the toolkit's checks need
# never see them), and no strings or booleans standing in for numbers.
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Integer = Annotated[int, Field(strict=True)]
# Seeds are non-negative and fit an unsigned 63-bit integer (numpy's and the solvers' seeds).
MAX_SEED = 2**63 - 1
Seed = Annotated[int, Field(strict=True, ge=0, le=MAX_SEED)]
#: Most drones one plan request may give (the number form and the list alike).
MAX_DRONES = 50
# Pairs arrive as JSON arrays: a list of exactly two numbers.
Pair = Annotated[list[Number], Field(min_length=2, max_length=2)]


class InputError(ValueError):
    """A request value the toolkit refused.

    Raised in a body's validator, it reaches the client as it is (a 422 naming ``field``),
    not as pydantic's wording.

    Attributes
    ----------
    field:
        The request field it came from, dotted (``"drones.1.speed_m_s"``).
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SceneBody(_Body):
    """``POST /api/scene``: a polygon to measure."""

    polygon: dict[str, Any] = Field(
        description="GeoJSON Polygon geometry, one-part MultiPolygon or Feature, [lon, lat] degrees"
    )


class GridBody(_Body):
    """``POST /api/grid``: the waypoints of a polygon."""

    polygon: dict[str, Any] = Field(
        description="GeoJSON Polygon geometry, one-part MultiPolygon or Feature, [lon, lat] degrees"
    )
    spacing_m: Pair = Field(
        description="[dy, dx]: north-south and east-west spacing in metres"
    )


# One drone of a fleet: the keys of a ``[[drone]]`` table (all optional; ``flight_time_s``
# null for no battery limit, JSON having no infinity; ``depot`` [lat, lon]).
DroneBody = DroneTable


class PlanBody(_Body):
    """``POST /api/plan``: routes for a fleet over a waypoint grid."""

    points: dict[str, Any] = Field(description="points FeatureCollection, as POST /api/grid returns")
    drones: (Annotated[int, Field(strict=True, ge=1, le=MAX_DRONES)]
             | Annotated[list[DroneBody], Field(max_length=MAX_DRONES)]) = Field(
        description=f"a number of default drones, or one object per drone (at most {MAX_DRONES})"
    )
    method: Literal["nearest", "solver"] = "solver"
    backend: Literal["auto", "ortools", "pyvrp"] = "auto"
    time_limit_s: Annotated[float, Field(strict=True, gt=0, le=3600, allow_inf_nan=False)] = 10.0
    seed: Seed = 0
    depot: Pair | None = Field(default=None, description="shared depot [lat, lon]; default waypoint 0")
    altitude_m: Annotated[float, Field(strict=True, gt=0, le=10_000, allow_inf_nan=False)] = Field(
        default=30.0, description="mission altitude above home for the QGroundControl files"
    )
    polygon: dict[str, Any] | None = Field(
        default=None, description="survey polygon (GeoJSON, lon/lat) to draw on the exported map"
    )

    @model_validator(mode="before")
    @classmethod
    def _flight_times(cls, data: Any) -> Any:
        # A drone's endurance must be positive (null is no limit); said of the key itself.
        drones = data.get("drones") if isinstance(data, dict) else None
        if not isinstance(drones, list) or len(drones) > MAX_DRONES:
            return data  # the list's length is refused as the field is read
        for k, drone in enumerate(drones):
            value = drone.get("flight_time_s") if isinstance(drone, dict) else None
            if isinstance(value, int | float) and not isinstance(value, bool) and not value > 0:
                raise InputError(f"drones.{k}.flight_time_s",
                                 f"must be greater than 0 (null for no battery limit), got {value}")
        return data


#: Most done waypoints one re-plan request may list (a plan has at most the server's
#: ``max_points``; this only bounds the list before it is read).
MAX_DONE = 1_000_000
Charge = Annotated[float, Field(strict=True, ge=0, le=1, allow_inf_nan=False)]


class ReplanBody(PlanBody):
    """``POST /api/replan``: the waypoints not done, re-planned among the drones not lost.

    The plan's own request (points, drones, depot, altitude) with the plan being flown and
    what has happened since; drone numbers and waypoint indices are the plan's.
    """

    plan: dict[str, Any] = Field(description="the plan being flown: a plan or re-plan job's result")
    done: Annotated[list[Integer], Field(max_length=MAX_DONE)] = Field(
        default_factory=list, description="indices of the waypoints already visited"
    )
    lost: Annotated[list[Integer], Field(max_length=MAX_DRONES)] = Field(
        default_factory=list, description="numbers of the drones lost"
    )
    at: Annotated[list[Pair | None], Field(max_length=MAX_DRONES)] | None = Field(
        default=None, description="per drone left, in drone order: [lat, lon] in the air, or null on the "
        "ground at its depot; default: over its last done waypoint"
    )
    charge: Annotated[list[Charge], Field(max_length=MAX_DRONES)] | None = Field(
        default=None, description="per drone left, its charge now (fraction of full); default: from the "
        "air time its route flew"
    )


class SearchBody(_Body):
    """``POST /api/search``: a Monte Carlo search experiment.

    With ``points``, the search runs on the surveyed grid: its cells become the configuration's
    ``[grid] cells`` before the configuration is checked (a configuration that gives another
    grid of its own is refused). With ``drones`` too (the planned fleet), the search runs in
    seconds: they become the configuration's ``[[drone]]`` tables and the points' spacing its
    ``[grid] spacing_m`` (:func:`~rocsafe_dbn.app.work.search_drones`).
    """

    config: ExperimentSpec = Field(
        default_factory=ExperimentSpec,
        description="simulate configuration: the TOML file's sections and keys, as JSON",
    )
    points: dict[str, Any] | None = Field(
        default=None, description="points FeatureCollection: search the surveyed grid"
    )
    model: dict[str, Any] | None = Field(
        default=None,
        description="the agents' declared search model, as `TwoTBN.save` writes it (the "
        "`[model] file` of a configuration file; the server opens no file a request names)",
    )
    world: dict[str, Any] | None = Field(
        default=None, description="the simulated world's declared model (the `[world] file`), likewise"
    )
    # The fleet becomes the configuration's [[drone]] tables as the body is read; a dump (the
    # job's payload) holds them there only, so that it reads back as the same body.
    drones: Annotated[list[DroneBody], Field(max_length=MAX_DRONES)] | None = Field(
        default=None, exclude=True, description="the planned fleet (the plan request's drone objects; needs points): "
        "the search then runs in seconds, each drone taking off from the surveyed cell nearest its "
        "depot (the configuration's [[drone]] tables and [grid] spacing_m)"
    )
    depot: Pair | None = Field(
        default=None, exclude=True, description="the fleet's shared depot [lat, lon], as in the plan request; "
        "default waypoint 0"
    )
    altitude_m: Annotated[float, Field(strict=True, gt=0, le=10_000, allow_inf_nan=False)] | None = Field(
        default=None, exclude=True, description="the plan's mission altitude (the drones' take-off and landing "
        "are timed at it); default each drone's altitude_m"
    )

    @model_validator(mode="before")
    @classmethod
    def _surveyed_grid(cls, data: Any, info: ValidationInfo) -> Any:
        if not isinstance(data, dict):
            return data
        from rocsafe_dbn.app import work

        # Before the configuration is validated (which would open a [model] file it names) and
        # before the points are read: the file keys refused, the sizes counted.
        work.check_request(data, (info.context or {}).get("limits", work.SEARCH_LIMITS))
        if not isinstance(data.get("points"), dict):
            return data
        config = data.get("config", {})
        if not isinstance(config, dict) or "grid" in config:
            return data
        from rocsafe_dbn.survey.points_io import points_from_geojson

        try:
            grid = points_from_geojson(data["points"])
        except ValueError:
            return data  # bad points: refused, naming them, when the search is prepared
        table: dict[str, Any] = {"cells": grid.cells.tolist()}
        if isinstance(data.get("drones"), list):
            # The planned fleet over the surveyed cells: the search in seconds.
            table["spacing_m"] = list(grid.spacing)
            config = {**config, "drone": work.search_drones(data, grid)}
        return {**data, "config": {**config, "grid": table}}

    @field_serializer("config")
    def _plain_config(self, config: ExperimentSpec) -> dict[str, Any]:
        # The configuration as its file would give it (it reads back as the same): a section
        # whose model is uploaded lists no builder keys (they are refused beside an upload).
        data = config.to_dict()
        for name in ("model", "world"):
            if getattr(self, name) is not None:
                data[name] = {k: v for k, v in data[name].items() if k not in MODEL_BUILDER_KEYS[name]}
        return data


class DroneFileBody(_Body):
    """``POST /api/drones``: a drone TOML file to read into a fleet."""

    toml: str = Field(description="the text of a drone file ([[drone]] tables)")
