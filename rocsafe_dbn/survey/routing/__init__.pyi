from .bounds import Bounds, lower_bound
from .nearest import round_robin_routes, round_robin_sorties
from .plan import (
    DroneRoute,
    Method,
    RoutePlan,
    SurveyProblem,
    evaluate_route,
    make_plan,
)
from .planner import Backend, plan_routes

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
