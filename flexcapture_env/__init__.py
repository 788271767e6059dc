"""FlexCapture: a free-floating space robot with flexible links capturing a target in orbit.

Layers, each depending only on the ones before it:
``config`` -> ``model`` (beam elements, equations of motion, compiled kernel, contact,
target) -> ``sim`` (time integration, robot + target world) -> ``planning`` and ``control``
(the paper's planner and controllers, the mission) -> ``envs`` (Gymnasium). Importing the
package registers ``FlexCapture-v0``, ``FlexCapturePaper-v0`` and ``FlexCaptureTumbling-v0`` with
Gymnasium.
"""
from flexcapture_env.config import ConfigError, load_config
from flexcapture_env.model import FlexibleSpaceRobot
from flexcapture_env.registration import register_envs
from flexcapture_env.sim import SimulationDiverged, SimulationResult, simulate

__all__ = [
    "ConfigError",
    "FlexibleSpaceRobot",
    "SimulationDiverged",
    "SimulationResult",
    "load_config",
    "simulate",
]
__version__ = "0.1.0"

register_envs()
