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

from pydantic import BaseModel, ConfigDict, Field, field_serializer, model_validator

from rocsafe_dbn.spec import DroneTable, ExperimentSpec

__all__ = [
    "DroneBody",
    "DroneFileBody",
    "GridBody",
    "PlanBody",
    "SceneBody",
    "SearchBody",
]

# Finite numbers only (JSON parsers accept NaN and Infinity; the toolkit's checks need
# never see them), and no strings or booleans standing in for numbers.
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Integer = Annotated[int, Field(strict=True)]
# Pairs arrive as JSON arrays: a list of exactly two numbers.
Pair = Annotated[list[Number], Field(min_length=2, max_length=2)]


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
    drones: Annotated[int, Field(strict=True, ge=1, le=50)] | list[DroneBody] = Field(
        description="a number of default drones, or one object per drone"
    )
    method: Literal["nearest", "solver"] = "solver"
    backend: Literal["auto", "ortools", "pyvrp"] = "auto"
    time_limit_s: Annotated[float, Field(strict=True, gt=0, le=3600, allow_inf_nan=False)] = 10.0
    seed: Integer = 0
    depot: Pair | None = Field(default=None, description="shared depot [lat, lon]; default waypoint 0")
    altitude_m: Annotated[float, Field(strict=True, gt=0, le=10_000, allow_inf_nan=False)] = Field(
        default=30.0, description="mission altitude above home for the QGroundControl files"
    )
    polygon: dict[str, Any] | None = Field(
        default=None, description="survey polygon (GeoJSON, lon/lat) to draw on the exported map"
    )


class SearchBody(_Body):
    """``POST /api/search``: a Monte Carlo search experiment.

    With ``points``, the search runs on the surveyed grid: its cells become the configuration's
    ``[grid] cells`` before the configuration is checked (a configuration that gives another
    grid of its own is refused).
    """

    config: ExperimentSpec = Field(
        default_factory=ExperimentSpec,
        description="simulate configuration: the TOML file's sections and keys, as JSON",
    )
    points: dict[str, Any] | None = Field(
        default=None, description="points FeatureCollection: search the surveyed grid"
    )

    @model_validator(mode="before")
    @classmethod
    def _surveyed_grid(cls, data: Any) -> Any:
        if not isinstance(data, dict) or not isinstance(data.get("points"), dict):
            return data
        config = data.get("config", {})
        if not isinstance(config, dict) or "grid" in config:
            return data
        from rocsafe_dbn.survey.points_io import points_from_geojson

        try:
            cells = points_from_geojson(data["points"]).cells.tolist()
        except ValueError:
            return data  # bad points: refused, naming them, when the search is prepared
        return {**data, "config": {**config, "grid": {"cells": cells}}}

    @field_serializer("config")
    def _plain_config(self, config: ExperimentSpec) -> dict[str, Any]:
        # The configuration as its file would give it (it reads back as the same).
        return config.to_dict()


class DroneFileBody(_Body):
    """``POST /api/drones``: a drone TOML file to read into a fleet."""

    toml: str = Field(description="the text of a drone file ([[drone]] tables)")
