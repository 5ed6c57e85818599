"""Routes for a team of drones over survey waypoints.

``nearest``: the nearest-neighbour round robin baseline (kd-tree); ``bounds``: lower
bounds on the longest route; ``solver`` (OR-Tools, batteries) and ``pyvrp_backend``
(PyVRP cap search): optimisers; ``plan``: problem and result types; ``planner``: the
entry point :func:`plan_routes`.
"""

from rocsafe_dbn.survey.routing.bounds import Bounds, lower_bound
from rocsafe_dbn.survey.routing.nearest import round_robin_routes, round_robin_sorties
from rocsafe_dbn.survey.routing.plan import (
    DroneRoute,
    Method,
    RoutePlan,
    SurveyProblem,
    evaluate_route,
    make_plan,
)
from rocsafe_dbn.survey.routing.planner import Backend, plan_routes

__all__ = [
    "Backend",
    "Bounds",
    "DroneRoute",
    "Method",
    "RoutePlan",
    "SurveyProblem",
    "evaluate_route",
    "lower_bound",
    "make_plan",
    "plan_routes",
    "round_robin_routes",
    "round_robin_sorties",
]
