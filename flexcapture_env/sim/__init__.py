"""Time integration: the AVF energy-momentum stepper (fast) and solve_ivp (reference)."""
from flexcapture_env.sim.simulate import SimulationResult, simulate
from flexcapture_env.sim.stepper import SimulationDiverged, Stepper

__all__ = ["SimulationDiverged", "SimulationResult", "Stepper", "simulate"]
