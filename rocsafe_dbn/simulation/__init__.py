"""The testbed (docs/concepts/simulation.md): configuration, the simulated world and agents, and the
vectorised Monte Carlo engine. The agents never see the world's targets."""

from rocsafe_dbn.models.radiation import CalibratedRates, RadiationSensor, calibrate
from rocsafe_dbn.simulation.agent import Agent, SearchResult, World, agent_from_config, search_once
from rocsafe_dbn.simulation.config import (
    CommsModel,
    ExperimentConfig,
    SensorKind,
    TargetMethod,
    config_from_dict,
    default_config,
    load_config,
)
from rocsafe_dbn.simulation.engine import BlockResult, run_block
from rocsafe_dbn.simulation.results import Records, ResultStore, Summary, summarise
from rocsafe_dbn.simulation.runner import ExperimentResult, run_experiment
from rocsafe_dbn.simulation.scenario import build_scenario, teams
from rocsafe_dbn.simulation.scenario_types import Scenario, SearchModels
from rocsafe_dbn.simulation.team import Team

__all__ = [
    "Agent",
    "BlockResult",
    "CalibratedRates",
    "CommsModel",
    "ExperimentConfig",
    "ExperimentResult",
    "RadiationSensor",
    "Records",
    "ResultStore",
    "Scenario",
    "SearchModels",
    "SearchResult",
    "SensorKind",
    "Summary",
    "TargetMethod",
    "Team",
    "World",
    "agent_from_config",
    "build_scenario",
    "calibrate",
    "config_from_dict",
    "default_config",
    "load_config",
    "run_block",
    "run_experiment",
    "search_once",
    "summarise",
    "teams",
]
