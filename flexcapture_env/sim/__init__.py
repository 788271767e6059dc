"""Time integration: implicit midpoint (fast) and solve_ivp (reference)."""
from flexcapture_env.sim.simulate import SimulationDiverged, SimulationResult, simulate

__all__ = ["SimulationDiverged", "SimulationResult", "simulate"]
