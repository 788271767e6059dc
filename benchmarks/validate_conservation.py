"""Full-length conservation runs of the physics acceptance (too long for the unit tests).

* momentum: free floating, smooth random joint torques, 10 s, default integrator and reference path;
* energy: no torque, no damping, 20 s from a static tip deflection (default integrator), 2 s reference.

Prints the drift relative to the scale for each; the unit tests run shorter versions.
Run: ``python benchmarks/validate_conservation.py`` (~3-4 min on 2 cores).
"""
from __future__ import annotations

import time

import numpy as np

from flexcapture_env import FlexibleSpaceRobot, load_config, simulate

TORQUE_NM = {"three_link": 1.0, "paper_2link": 0.2}
TIP_FORCE_N = {"three_link": 2.0, "paper_2link": 50.0}
REFERENCE_ENERGY_S = {"three_link": 2.0, "paper_2link": 0.5}


def smooth_torque(n, amplitude, seed=0):
    rng = np.random.default_rng(seed)
    a = amplitude * rng.normal(size=(3, n)) / 3
    w = rng.uniform(0.5, 3.0, size=(3, n))
    return lambda t, q=None, qd=None: np.sum(a * np.sin(w * t), axis=0)


def static_deflection(robot, tip_force):
    """Equilibrium of the links under a transverse force on the last tip, base and joints held."""
    q, _ = robot.zero_state()
    free = np.arange(robot.n_dof)[robot.flex_slice]
    Q = np.zeros(robot.n_dof)
    Q[robot.tip_indices(robot.n_links - 1)[1]] = tip_force
    for _ in range(50):
        step = np.linalg.solve(robot.stiffness_matrix(q)[np.ix_(free, free)], -(robot.elastic_forces(q) - Q)[free])
        q[free] += step
        if np.max(np.abs(step)) < 1e-15:
            break
    return q


def momentum_drift(robot, res):
    P = np.array([robot.momentum(q, qd) for q, qd in zip(res.q, res.qd)])
    scale = np.max(np.abs(P), axis=0)
    return np.max(np.abs(P - P[0]), axis=0) / scale


def main() -> None:
    for name in ("three_link", "paper_2link"):
        cfg = load_config(name)
        robot = FlexibleSpaceRobot(cfg)
        dt = cfg.simulation.dt_s
        q0, qd0 = robot.zero_state()
        qd0[robot.joint_slice] = 0.2
        qd0[0] = 0.01
        tau = smooth_torque(robot.n_joints, TORQUE_NM[name])
        for method, duration in (("avf", 10.0), ("reference", 10.0)):
            start = time.perf_counter()
            res = simulate(robot, q0, qd0, duration, dt, torque=tau, method=method)
            drift = momentum_drift(robot, res)
            print(f"{name:<12} momentum {method:<9} {duration:>5.1f} s: "
                  f"drift/scale p_x {drift[0]:.2e} p_y {drift[1]:.2e} "
                  f"L_z {drift[2]:.2e}  ({time.perf_counter() - start:.0f} s wall)")
        undamped = FlexibleSpaceRobot(load_config(name, overrides={"robot": {"stiffness_damping_s": 0.0}}))
        qs = static_deflection(undamped, TIP_FORCE_N[name])
        for method, duration in (("avf", 20.0), ("reference", REFERENCE_ENERGY_S[name])):
            start = time.perf_counter()
            res = simulate(undamped, qs, np.zeros(robot.n_dof), duration, dt, method=method)
            E = np.array([undamped.kinetic_energy(q, qd) + undamped.strain_energy(q) for q, qd in zip(res.q, res.qd)])
            print(f"{name:<12} energy   {method:<9} {duration:>5.1f} s: "
                  f"|E - E0|/E0 max {np.max(np.abs(E - E[0])) / E[0]:.2e}"
                  f"  ({time.perf_counter() - start:.0f} s wall)")


if __name__ == "__main__":
    main()
