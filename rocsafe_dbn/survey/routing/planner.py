"""Planning entry point: nearest neighbour, or a solver started from it."""

from __future__ import annotations

import enum
import sys
import time

from tqdm import tqdm

from rocsafe_dbn.survey.routing.bounds import lower_bound
from rocsafe_dbn.survey.routing.nearest import round_robin_sorties, tour_split_sorties
from rocsafe_dbn.survey.routing.plan import Method, RoutePlan, SurveyProblem, make_plan

__all__ = ["Backend", "plan_routes"]


class Backend(enum.Enum):
    """Which optimiser a :attr:`Method.SOLVER` plan uses."""

    AUTO = "auto"  # PyVRP without battery limits, the sortie search with them
    ORTOOLS = "ortools"
    PYVRP = "pyvrp"
    SORTIES = "sorties"  # split of a giant tour + local search across sorties


def plan_routes(
    problem: SurveyProblem,
    method: Method = Method.SOLVER,
    time_limit_s: float = 30.0,
    backend: Backend = Backend.AUTO,
    progress: bool = False,
    seed: int = 0,
) -> RoutePlan:
    """Routes for every drone, minimising the longest route time.

    Parameters
    ----------
    problem:
        Waypoints, depot and drones.
    method:
        :attr:`Method.NEAREST`: the source's round robin (instant).
        :attr:`Method.SOLVER`: start from the best of the round robin, its
        earliest-finish variant and a nearest-neighbour tour cut into one stretch per
        drone (:func:`~rocsafe_dbn.survey.routing.nearest.tour_split_sorties`), then
        improve with ``backend`` until ``time_limit_s``.
    time_limit_s:
        Wall-clock budget of the solver, seconds (> 0). The best plan found so far is
        returned when it runs out; never worse than the nearest-neighbour start.
    backend:
        :attr:`Backend.PYVRP` cannot model recharges and is refused when a drone has a
        finite flight time; :attr:`Backend.SORTIES` is the battery-aware search of
        :mod:`~rocsafe_dbn.survey.routing.sortie_search` (optimal split of a giant tour,
        then local search across sorties); :attr:`Backend.ORTOOLS` the recharge-node model
        of :mod:`~rocsafe_dbn.survey.routing.solver`. :attr:`Backend.AUTO` picks PyVRP
        without battery limits (measured better on large lattices) and the sortie search
        with them, after half the budget of PyVRP on single-sortie plans within each
        drone's initial charge when the start needs no recharge (backend ``"pyvrp"`` if
        that plan is kept and not improved, ``"pyvrp+sorties"`` if the search then
        improved it). Every solver plan's sorties are made 2-opt optimal (no sortie
        crosses itself); the ``NEAREST`` plan is the source's algorithm, untouched.
    progress:
        Show a tqdm bar on stderr with the best longest route so far.
    seed:
        Solver random seed (PyVRP, the sortie search); same seed, same machine load: same
        plan.

    Returns
    -------
    RoutePlan
        Routes, their lengths and times, and the lower bound and even-split figures.

    Raises
    ------
    ValueError
        On a non-positive time limit, an impossible battery range, or PyVRP with batteries.
    """
    if not isinstance(method, Method):
        raise ValueError(f"method must be a Method, got {method!r}")
    if not isinstance(backend, Backend):
        raise ValueError(f"backend must be a Backend, got {backend!r}")
    if not time_limit_s > 0:
        raise ValueError(f"time_limit_s must be positive, got {time_limit_s!r}")
    if backend is Backend.PYVRP and problem.has_battery_limits:
        raise ValueError(
            "the PyVRP backend does not model battery limits; use Backend.SORTIES (or AUTO)"
        )
    if backend is Backend.ORTOOLS and problem.starts_late:
        raise ValueError(
            "the OR-Tools backend does not model drones that are ready only later (a re-plan "
            "with drones in the air); use Backend.SORTIES, PYVRP or AUTO"
        )
    clock = time.perf_counter()
    bound = lower_bound(problem).time_s
    single = problem.subset([0])
    single_plan = make_plan(single, round_robin_sorties(single), Method.NEAREST, "nearest", 0.0, 0.0)
    even = single_plan.longest_time_s / problem.k

    def build(sorties, m, name):
        return make_plan(problem, sorties, m, name, bound, even)

    nearest = build(round_robin_sorties(problem), Method.NEAREST, "nearest")
    if method is Method.NEAREST:
        return nearest
    balanced = build(round_robin_sorties(problem, earliest_first=True), Method.SOLVER, "nearest")
    best = min((nearest, balanced), key=lambda p: p.longest_time_s)
    split = build(tour_split_sorties(problem, best.longest_time_s, bound), Method.SOLVER, "nearest")
    if split.longest_time_s < best.longest_time_s and all(r.battery_ok for r in split.routes):
        best = split
    start = [[s.tolist() for s in r.sorties] for r in best.routes]
    budget = time_limit_s - (time.perf_counter() - clock)
    if budget <= 0.5:
        return best

    bar = tqdm(
        total=round(budget, 1), unit="s", desc="planning", file=sys.stderr, disable=not progress,
        bar_format="{desc}: {n:.0f}/{total:.0f} s |{bar}| {postfix}",
    )

    def report(elapsed: float, longest: float) -> None:
        bar.set_postfix_str(
            f"longest {longest:.0f} s, bound {bound:.0f} s ({longest / bound:.3f}x)", refresh=False
        )
        bar.update(max(0.0, min(round(elapsed, 1), bar.total) - bar.n))  # redraws at most every 0.1 s

    use_pyvrp = backend is Backend.PYVRP or (backend is Backend.AUTO and not problem.has_battery_limits)
    use_sorties = backend is Backend.SORTIES or (backend is Backend.AUTO and problem.has_battery_limits)
    # With batteries and a start that needs no recharge, AUTO first lets PyVRP search
    # single-sortie plans within each drone's initial charge (it balances the longest
    # route well when no recharge is worth its time), then the sortie search, which may
    # add recharges, continues from the better plan for the rest of the budget.
    no_recharge_first = (
        backend is Backend.AUTO
        and problem.has_battery_limits
        and all(r.recharges == 0 and len(r.sorties) <= 1 for r in best.routes)
    )
    try:
        if use_pyvrp:
            from rocsafe_dbn.survey.routing.pyvrp_backend import cap_search

            flat = [[w for sortie in r for w in sortie] for r in start]
            routes = cap_search(problem, flat, bound, budget, seed, report)
            sorties: list[list[list[int]]] | None = [[r] if r else [] for r in routes]
            name = "pyvrp"
        else:
            name = "sorties" if use_sorties else "ortools"
            if no_recharge_first:
                from rocsafe_dbn.survey.routing.pyvrp_backend import cap_search

                limits = [d.usable_s(d.initial_charge, problem.reserve) for d in problem.drones]
                flat = [[w for sortie in r for w in sortie] for r in start]
                routes = cap_search(problem, flat, bound, budget / 2, seed, report, air_limit_s=limits)
                candidate = build([[r] if r else [] for r in routes], Method.SOLVER, "pyvrp")
                if all(r.battery_ok for r in candidate.routes) and candidate.longest_time_s < best.longest_time_s:
                    best = candidate
                    start = [[s.tolist() for s in r.sorties] for r in best.routes]
                    name = "pyvrp+sorties"
            offset = time.perf_counter() - clock - (time_limit_s - budget)  # seconds already spent

            def report_after(elapsed: float, longest: float) -> None:
                report(offset + elapsed, longest)

            if use_sorties:
                from rocsafe_dbn.survey.routing.pyvrp_backend import battery_sorties
                from rocsafe_dbn.survey.routing.sortie_search import sortie_search

                # PyVRP is good at duration-limited sorties of least total air time; the
                # sortie search then balances them among the drones.
                remaining = budget - offset
                pyvrp_s = min(0.5 * remaining, max(0.2, 0.03 * problem.n))
                clock_pyvrp = time.perf_counter()
                pooled = battery_sorties(problem, pyvrp_s, seed)
                offset += time.perf_counter() - clock_pyvrp
                sorties = sortie_search(
                    problem, start, bound, budget - offset, seed, report_after,
                    starts=[pooled] if pooled is not None else [],
                )
            else:
                from rocsafe_dbn.survey.routing.solver import solve_ortools

                sorties = solve_ortools(problem, start, budget - offset, report_after)
    finally:
        bar.close()
    if sorties is not None:
        candidate = build(_two_opt(problem, sorties), Method.SOLVER, name)
        if all(r.battery_ok for r in candidate.routes) and candidate.longest_time_s < best.longest_time_s:
            best = candidate
    # Whatever plan is kept, no sortie crosses itself (2-opt only shortens a sortie).
    return build(_two_opt(problem, [[s.tolist() for s in r.sorties] for r in best.routes]), best.method, best.backend)


def _two_opt(problem: SurveyProblem, sorties: list[list[list[int]]]) -> list[list[list[int]]]:
    from rocsafe_dbn.survey.routing.sortie_search import two_opt_order

    return [[two_opt_order(problem.xy, problem.depots[k], s) for s in r] for k, r in enumerate(sorties)]
