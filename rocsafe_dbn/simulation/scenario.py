"""From configuration to the built scenario: the one place where the configuration's sections
become models, strategies and settings (docs/concepts/simulation.md).

:func:`build_scenario` makes, once per experiment, everything a run needs: the grid, the teams,
the world model and each agent's model, the priors, the sensors (as the models' CPDs), the
SPRT, the strategies, the target method and limit, the comms model and the run settings, as a
frozen, picklable :class:`~rocsafe_dbn.simulation.scenario_types.Scenario`. Every check that
involves several sections is made here, before anything is written: a model file that does not
fit the team, a world and a model on different grids, agents whose models need different
filters, several agents on a moving target with lossy comms, the occupancy method on a moving
target. Everything after it (the engine, the kernels, the reference loop, the result records)
reads the scenario, never the sections: a sensor's rates are those of its CPD, the target's
motion that of its transition CPD.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import numpy as np

from rocsafe_dbn.choices import CommsModel, FilterChoice, Motion, SensorKind, TargetMethod
from rocsafe_dbn.inference.choice import FilterKind, filter_kind
from rocsafe_dbn.models import RandomWalk, TwoTBN, grid_search_model, world_model
from rocsafe_dbn.models.cpds import StaticCPD
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.sensors import BinarySensor, SensorRates
from rocsafe_dbn.simulation.config import ExperimentConfig, ModelConfig, WorldConfig
from rocsafe_dbn.simulation.engine import _check_exact_team, _kernel_models, _plain_but_moving
from rocsafe_dbn.simulation.scenario_types import (
    CommsSettings,
    PriorSettings,
    RunSettings,
    Scenario,
    Scene,
    SearchModels,
)
from rocsafe_dbn.simulation.survey_prior import (
    SurveyPlan,
    planned_survey,
    read_survey_readings,
    survey_route,
    world_target_prior,
)
from rocsafe_dbn.simulation.team import Team
from rocsafe_dbn.spec.drones import BATTERY_RESERVE
from rocsafe_dbn.sprt import SPRT
from rocsafe_dbn.strategies import Strategy, StrategyName, make_strategy, strategy_parameters

__all__ = ["Scenario", "SearchModels", "build_scenario", "build_scene", "build_strategy", "config_grid",
           "modelled_rates", "target_motion", "teams"]


def build_scenario(config: ExperimentConfig) -> Scenario:
    """The built scenario of ``config``: every model, strategy and setting a run needs.

    Parameters
    ----------
    config
        A validated experiment configuration (each section checked on its own).

    Returns
    -------
    Scenario
        Frozen and picklable; the engine, the runners and :class:`~rocsafe_dbn.simulation.agent.Agent`
        take it.

    Raises
    ------
    ValueError
        On a contradiction between sections (the message names the keys), a model file that
        cannot be read or does not fit the team; raised before anything is written.

    Examples
    --------
    >>> from rocsafe_dbn.simulation import default_config
    >>> scenario = build_scenario(default_config().with_strategies(["saccadic", "sweep"]))
    >>> [t.label for t in scenario.teams], scenario.grid.n_cells, scenario.models[0].filter.value
    (['saccadic', 'sweep'], 100, 'grid')
    """
    all_teams = tuple(teams(config))
    built: dict[Any, SearchModels] = {}
    models = []
    for team in all_teams:
        key: Any = (team.size, team.sensors, team.true_sensors)
        try:
            hash(key)
        except TypeError:  # a sensor that cannot be hashed: build per team
            key = team.label
        if key not in built:
            built[key] = _checked(config, team, _build(config, team))
        models.append(built[key])
    grid = models[0].grid
    scene = build_scene(config, grid)
    if scene is not None:
        for team, built_models in zip(all_teams, models):
            _check_timed(config, team, built_models, scene)
    fpr, fnr = modelled_rates(config)
    shared = {"epsilon": config.search.epsilon, "radius": config.search.radius,
              "look_cost": config.search.look_cost, "travel_cost": config.search.travel_cost,
              "fpr": fpr, "fnr": fnr}
    names = sorted({s for t in all_teams for s in t.strategies}, key=list(StrategyName).index)
    return Scenario(
        grid=grid,
        teams=all_teams,
        models=tuple(models),
        strategies={name: build_strategy(name, grid, config, scene) for name in names},
        strategy_parameters=shared,
        prior=PriorSettings(config.model.prior, config.model.p_present, config.model.prior_variance),
        target_motion=target_motion(config.model),
        filter_choice=config.model.filter,
        sprt=SPRT(config.sprt.alpha, config.sprt.beta, config.sprt.statistic),
        method=config.search.method,
        target_limit=config.search.target_limit,
        targets=config.search.targets,
        comms=CommsSettings(config.comms.model, config.comms.range),
        run=RunSettings(config.run.runs, config.run.seed, config.run.block_size, config.run.max_steps),
        fingerprint=config.fingerprint(),
        settings=config.to_dict(),
        survey=_survey(config, grid, tuple(models)),
        scene=scene,
    )


def build_scene(config: ExperimentConfig, grid: Grid) -> Scene | None:
    """The scene ``[grid] spacing_m`` and the ``[[drone]]`` tables declare (None without them):
    the cells in metres (rows north-south) and each drone's flight parameters and depot."""
    spacing = config.grid.spacing
    if spacing is None or not config.drone:
        return None
    drones = [d.flight() for d in config.drone]
    return Scene(
        xy_m=grid.coordinates * np.asarray(spacing, dtype=float),
        depots=np.array([d.depot for d in config.drone], dtype=np.int64),
        speed_m_s=np.array([d.speed_m_s for d in drones]),
        sample_time_s=np.array([d.sample_time_s for d in drones]),
        flight_time_s=np.array([d.flight_time_s for d in drones]),
        initial_charge=np.array([d.initial_charge for d in drones]),
        recharge_time_s=np.array([d.recharge_time_s for d in drones]),
        climb_s=np.array([d.climb_s for d in drones]),
        descent_s=np.array([d.descent_s for d in drones]),
        reserve=BATTERY_RESERVE,
    )


def _check_timed(config: ExperimentConfig, team: Team, models: SearchModels, scene: Scene) -> None:
    """What the timed engine needs: a static target on the grid fast path, the sequential
    method, perfect comms, and every cell within every drone's reach on a full battery."""
    keys = "[grid] spacing_m and [[drone]]"
    if config.search.method is not TargetMethod.SEQUENTIAL:
        raise ValueError(f"the search in seconds ({keys}) runs the sequential method; got "
                         f"[search] method = {config.search.method.value!r}")
    if config.comms.model is not CommsModel.PERFECT:
        raise ValueError(f"the search in seconds ({keys}) shares every reading when it is taken "
                         f"(perfect comms); [comms] model = {config.comms.model.value!r} is not "
                         f"supported there yet")
    if not models.static_world or models.filter is not FilterKind.STATIC_TARGET:
        raise ValueError(f"the search in seconds ({keys}) needs a static target on the grid "
                         f"fast path (static [world] and [model], binary detectors, [model] "
                         f"filter = \"auto\"); got the {models.filter.value} filter"
                         + ("" if models.static_world else " and a moving target"))
    if not np.allclose(models.target_priors, models.target_priors[0]):
        raise ValueError(f"the search in seconds ({keys}) keeps one shared belief: the agents' "
                         f"priors must agree")
    need, full = scene.round_trip_s(), scene.full_s
    out = need > full[:, None] + 1e-9
    if out.any():
        a, cell = (int(v[0]) for v in np.nonzero(out))
        row, col = (int(v) for v in models.grid.coordinates[cell])
        raise ValueError(
            f"drone {a + 1} cannot reach cell {cell} (row {row}, col {col}) from its "
            f"depot (cell {int(scene.depots[a])}) and return on a full battery: the sortie needs "
            f"{need[a, cell]:.1f} s of air time (take-off, flight, one reading, return, landing) "
            f"but drone {a + 1}.flight_time_s = {scene.flight_time_s[a]:g} leaves "
            f"{full[a]:.1f} s above the {BATTERY_RESERVE:.0%} reserve; raise flight_time_s, "
            f"lower altitude_m or move the depot")


def search_models(config: ExperimentConfig, team: Team) -> SearchModels:
    """Deprecated: ``build_scenario(config).models_of(team)``."""
    warnings.warn("search_models(config, team) is deprecated; use "
                  "build_scenario(config).models_of(team)", DeprecationWarning, stacklevel=2)
    return build_scenario(config).models_of(team)


def config_grid(config: ExperimentConfig) -> Grid:
    """The grid ``[grid]`` declares: its explicit cells, or the ``rows x cols`` lattice."""
    if config.grid.cells is not None:
        return Grid.from_cells(list(config.grid.cells))
    return Grid.lattice(config.grid.rows, config.grid.cols)


def modelled_rates(config: ExperimentConfig) -> tuple[float, float]:
    """The agents' shared sensor model ``(fpr, fnr)``: ``[model]``, or with
    ``calibrated = true`` what the true sensor implies (for the radiation sensor, the
    grid-average rates of :func:`~rocsafe_dbn.models.radiation.calibrate`)."""
    if not config.model.calibrated:
        return config.model.fpr, config.model.fnr
    if config.sensor.kind is SensorKind.BINARY:
        return config.sensor.fpr, config.sensor.fnr
    from rocsafe_dbn.models.radiation import calibrate

    rates = calibrate(radiation_sensor(config), config_grid(config))
    # Keep the fast path's rates strictly inside (0, 1).
    clip = lambda p: float(min(max(p, 1e-9), 1.0 - 1e-9))  # noqa: E731
    return clip(rates.fpr_mean), clip(rates.fnr)


def radiation_sensor(config: ExperimentConfig) -> Any:
    from rocsafe_dbn.models.radiation import RadiationSensor

    return RadiationSensor(**dataclasses.asdict(config.radiation))


def teams(config: ExperimentConfig) -> list[Team]:
    """The teams an experiment compares: one per listed strategy, or the one declared team."""
    grid = config_grid(config)
    model_fpr, model_fnr = modelled_rates(config)
    radiation = radiation_sensor(config) if config.sensor.kind is SensorKind.RADIATION else None

    def true_sensor(fpr: float | None, fnr: float | None) -> Any:
        if radiation is not None:
            return radiation
        return SensorRates(config.sensor.fpr if fpr is None else fpr,
                           config.sensor.fnr if fnr is None else fnr)

    if config.agent:
        strategies = tuple(a.strategy or config.search.strategy[0] for a in config.agent)
        label = strategies[0].value if len(set(strategies)) == 1 else "mixed(" + "+".join(
            s.value for s in strategies) + ")"
        return [Team(
            label=label,
            strategies=strategies,
            sensors=tuple(BinarySensor(model_fpr if a.fpr is None else a.fpr,
                                       model_fnr if a.fnr is None else a.fnr) for a in config.agent),
            true_sensors=tuple(true_sensor(a.true_fpr, a.true_fnr) for a in config.agent),
            starts=_depots(config, np.array([-1 if a.start is None else grid.index(a.start)
                                             for a in config.agent], dtype=np.int64)),
        )]
    k = config.search.agents
    return [Team(
        label=s.value,
        strategies=(s,) * k,
        sensors=(BinarySensor(model_fpr, model_fnr),) * k,
        true_sensors=(true_sensor(None, None),) * k,
        starts=_depots(config, np.full(k, -1, dtype=np.int64)),
    ) for s in config.search.strategy]


def _depots(config: ExperimentConfig, starts: np.ndarray) -> np.ndarray:
    """The drones start at their depots (with ``[[drone]]`` tables)."""
    if not config.drone:
        return starts
    return np.array([d.depot for d in config.drone], dtype=np.int64)


def build_strategy(name: StrategyName, grid: Grid, config: ExperimentConfig,
                   scene: Scene | None = None) -> Strategy:
    """The strategy ``name`` with its parameters taken from the ``[search]`` section; with a
    scene, ``sweep`` walks the survey's route over the cells in metres."""
    fpr, fnr = modelled_rates(config)
    shared: dict[str, Any] = {"epsilon": config.search.epsilon, "radius": config.search.radius,
                              "look_cost": config.search.look_cost,
                              "travel_cost": config.search.travel_cost, "fpr": fpr, "fnr": fnr}
    if scene is not None:
        from rocsafe_dbn.survey.coverage import coverage_path

        shared["path"] = coverage_path(scene.xy_m)
    params = {k: v for k, v in shared.items() if k in strategy_parameters(name)}
    return make_strategy(name, grid, **params)


def target_motion(section: WorldConfig | ModelConfig) -> RandomWalk | None:
    """The target's motion a ``[world]`` or ``[model]`` section declares (None: static)."""
    if section.motion is Motion.STATIC:
        return None
    return RandomWalk(section.stay, section.connectivity)


def _build(config: ExperimentConfig, team: Team) -> SearchModels:
    if config.model.file is not None:
        loaded = _load_search_model("model", config.model.file, agents=1)
        if any(a.fpr is not None or a.fnr is not None for a in config.agent):
            raise ValueError("[model] file declares the agents' sensor; remove fpr/fnr from the "
                             "[[agent]] tables")
        agents = (loaded,) * team.size
        assert loaded.layout is not None
        grid = loaded.layout.grid
    else:
        grid = config_grid(config)
        built: dict[object, TwoTBN] = {}
        for sensor in team.sensors:
            if sensor not in built:
                # The prior's spatial shape is applied per run by the engine (a Gaussian is
                # centred on each run's target); the model carries p_present over a uniform shape.
                built[sensor] = grid_search_model(grid, [sensor], config.model.p_present,
                                                  motion=target_motion(config.model))
        agents = tuple(built[s] for s in team.sensors)
    if config.world.file is not None:
        world = _load_search_model("world", config.world.file, agents=team.size)
    else:
        world = world_model(grid, team.true_sensors, config.search.targets,
                            motion=target_motion(config.world))
    assert world.layout is not None
    if not _same_cells(world.layout.grid, grid):
        raise ValueError(f"[world] and [model] are on different grids ({world.layout.grid.n_cells} "
                         f"and {grid.n_cells} cells, or the cells differ)")
    kinds = {filter_kind(m) for m in agents}
    if len(kinds) != 1:
        raise ValueError("the agents' models need the same structure (one filter for all)")
    chosen = {FilterChoice.EXACT: FilterKind.EXACT, FilterChoice.PARTICLE: FilterKind.PARTICLE}
    kind = chosen.get(config.model.filter) or kinds.pop()
    return SearchModels(grid, world, agents, kind, config.model.particles)


def _survey(config: ExperimentConfig, grid: Grid,
            models: tuple[SearchModels, ...]) -> SurveyPlan | None:
    """The survey the search starts from (``[survey]``), after the checks it needs: a static
    target in the agents' models, binary detectors (their update), the sequential method; for
    the survey flown first also a static world read by binary or radiation detectors at the
    drones' cells (what :func:`~rocsafe_dbn.simulation.survey_prior.draw_survey_readings` draws).
    With a scene the survey flown first is the fleet's planned survey
    (:func:`~rocsafe_dbn.simulation.survey_prior.planned_survey`, its ``time_s`` the plan's)."""
    section = config.survey
    if not section.first and section.readings is None:
        return None
    key = "[survey] first = true" if section.first else f"[survey] readings = {section.readings!r}"
    if config.search.method is TargetMethod.OCCUPANCY:
        raise ValueError(f'{key} starts the sequential search from the survey\'s posterior; '
                         f'[search] method = "occupancy" is not supported with it')
    for built in models:
        for agent in built.agents:
            assert agent.hypothesis is not None
            if not isinstance(agent.transition_cpd(agent.hypothesis.variables[0]), StaticCPD):
                raise ValueError(f"{key} needs a static target in the agents' model ([model] "
                                 f'motion = "static"): a moving target\'s survey posterior is '
                                 f"not supported")
        if any(s is None for s in built.agent_sensors()):
            raise ValueError(f"{key} needs binary detectors in the agents' models (the survey's "
                             f"readings are 0/1 readings of a cell)")
        if section.first and not (built.static_world and _plain_but_moving(built)):
            raise ValueError(f"{key} draws the survey's readings from the world's detectors: it "
                             f'needs a static target ([world] motion = "static") read by a binary '
                             f"or radiation detector at each drone's cell (a [world] file "
                             f"declaring another world is not supported)")
        if not section.first and (world_target_prior(built.world) is None
                                  or not _plain_but_moving(built)):
            raise ValueError(f"{key}: the simulated runs draw their target from the world's "
                             f"posterior given the file's readings, which needs the built-in "
                             f"world with at most one target ([search] targets <= 1, no [world] "
                             f"file) read by a binary or radiation detector")
    spacing = config.grid.spacing
    if section.first and spacing is not None and config.drone:
        # A search in seconds: the fleet flies the survey planner's routes from its depots.
        plan, _ = planned_survey(grid, spacing, [d.flight() for d in config.drone],
                                 [d.depot for d in config.drone])
        return plan
    if section.first:
        return survey_route(grid, len(models[0].agents))
    waypoints = None
    if config.grid.points is not None:  # lat,lon rows go to the surveyed waypoints' cells
        from rocsafe_dbn.survey.points_io import read_points_geojson

        waypoints = read_points_geojson(config.grid.points)
    return read_survey_readings(section.readings, grid, waypoints)  # type: ignore[arg-type]


def _load_search_model(section: str, path: str, agents: int) -> TwoTBN:
    try:
        model = TwoTBN.load(path, world=section == "world")
    except (ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{section}.file: {path!r} is not a model file ({error})") from None
    if model.hypothesis is None or model.layout is None:
        raise ValueError(f"{section}.file: {path!r} is not a search model (it declares no "
                         "hypothesis or no agent layout)")
    if len(model.layout.actions) != agents:
        raise ValueError(f"{section}.file: {path!r} declares {len(model.layout.actions)} agent(s), "
                         f"the team has {agents}")
    if section == "model" and len(model.hypothesis.variables) != 1:
        raise ValueError(f"model.file: {path!r} must ask about one target variable "
                         f"(the hypothesis names {list(model.hypothesis.variables)})")
    return model


def _same_cells(a: Grid, b: Grid) -> bool:
    return a.n_cells == b.n_cells and bool(np.array_equal(a.coordinates, b.coordinates))


def _checked(config: ExperimentConfig, team: Team, models: SearchModels) -> SearchModels:
    """``models`` after the checks that involve the team, the method and the comms; with the
    evidence the exact filters need besides each agent's target reading."""
    A = team.size
    if config.search.method is TargetMethod.OCCUPANCY:
        if A > 1 and config.comms.model is not CommsModel.PERFECT:
            raise ValueError(
                f'[search] method = "occupancy" supports several agents only with perfect '
                f'communication ([comms] model = "perfect"), got {config.comms.model.value!r}'
            )
        if not models.static_world:
            raise ValueError('[search] method = "occupancy" needs a static target ([world] motion = "static")')
        if any(s is None for s in models.agent_sensors()):
            raise ValueError('[search] method = "occupancy" needs binary detectors in the agents\' models')
        return models
    if models.filter is FilterKind.STATIC_TARGET:
        if any(s is None for s in models.agent_sensors()):
            raise ValueError("the static-target fast path needs each agent's binary sensor CPD")
        return models
    # The compiled kernel also runs some searches the exact filter's loop refuses (several
    # agents on a moving target with lossy comms); the loop's checks apply to the others.
    kernel = _kernel_models(config.model.filter, models, team) is not None
    extra = _check_exact_team(config.comms.model, models, team=not kernel)
    return dataclasses.replace(models, extra_evidence=extra)
