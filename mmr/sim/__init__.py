"""The simulated robot: a world from a scenario file, sensor models, and the simulator component.

    from mmr.sim import Simulator, load_scenario, sim_config
    for t, key, message in Simulator(sim_config(scenario="away")).events(5.0): ...
"""

from mmr.sim.config import SimConfig, sim_config
from mmr.sim.scenario import Scenario, ScenarioError, load_scenario
from mmr.sim.simulator import Simulator
from mmr.sim.world import World

__all__ = ["Scenario", "ScenarioError", "SimConfig", "Simulator", "World", "load_scenario", "sim_config"]
