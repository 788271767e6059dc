"""Physics model: beam elements, the readable equations, the compiled kernel, the robot class."""
from flexcapture_env.model.robot import FlexibleSpaceRobot

__all__ = ["FlexibleSpaceRobot"]
