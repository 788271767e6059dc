"""Physics steps per second of the default integrator, single process, for both shipped configs.

Two figures per config, over a 10 s joint manoeuvre (smooth sinusoidal torques, the arm
moving and vibrating, free-floating base) at the config's dt:

* ``compiled``: torque held over a 10 ms control period and 10 physics steps run in one
  compiled call (``Stepper.advance``), which is how the environment steps the physics;
* ``simulate()``: one Python torque callback per physics step (the validation entry point).

Run: ``python benchmarks/bench_physics.py``  (the first run compiles the kernel, ~30 s, cached).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from flexcapture_env import FlexibleSpaceRobot, load_config, simulate
from flexcapture_env.sim import Stepper

CONTROL_PERIOD_S = 0.01
DURATION_S = 10.0
#: torque amplitude [N m] per config, enough to swing the arm through ~1 rad
TORQUE_AMPLITUDE_NM = {"three_link": 2.0, "paper_2link": 0.3}


def manoeuvre_torque(n_joints: int, amplitude: float):
    rng = np.random.default_rng(0)
    a = amplitude * rng.normal(size=(3, n_joints)) / 3
    w = rng.uniform(0.5, 3.0, size=(3, n_joints))
    return lambda t, q=None, qd=None: np.sum(a * np.sin(w * t), axis=0)


def bench_compiled(robot: FlexibleSpaceRobot, dt: float, torque) -> tuple[float, float]:
    stepper = Stepper(robot)
    state = stepper.start(*robot.zero_state())
    n_sub = int(round(CONTROL_PERIOD_S / dt))
    n_periods = int(round(DURATION_S / CONTROL_PERIOD_S))
    Q = np.zeros(robot.n_dof)
    iterations = 0
    start = time.perf_counter()
    for k in range(n_periods):
        Q[robot.joint_slice] = torque(k * CONTROL_PERIOD_S)
        state = stepper.advance(state, Q, k * CONTROL_PERIOD_S, dt, n_sub)
        iterations += stepper.iterations
    elapsed = time.perf_counter() - start
    steps = n_periods * n_sub
    return steps / elapsed, iterations / steps


def bench_simulate(robot: FlexibleSpaceRobot, dt: float, torque) -> float:
    q0, qd0 = robot.zero_state()
    start = time.perf_counter()
    res = simulate(robot, q0, qd0, DURATION_S, dt, torque=torque)
    return (len(res.t) - 1) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--configs", nargs="+", default=["three_link", "paper_2link"])
    args = parser.parse_args()
    print(f"{'config':<12} {'n_dof':>5} {'dt [ms]':>8} {'compiled [steps/s]':>19} {'Newton it/step':>15} "
          f"{'simulate() [steps/s]':>21}")
    for name in args.configs:
        cfg = load_config(name)
        robot = FlexibleSpaceRobot(cfg)
        dt = cfg.simulation.dt_s
        torque = manoeuvre_torque(robot.n_joints, TORQUE_AMPLITUDE_NM.get(name, 1.0))
        bench_compiled(robot, dt, torque)  # compile / warm up
        rate, its = bench_compiled(robot, dt, torque)
        rate_sim = bench_simulate(robot, dt, torque)
        print(f"{name:<12} {robot.n_dof:>5} {dt * 1e3:>8.2f} {rate:>19,.0f} {its:>15.2f} {rate_sim:>21,.0f}")


if __name__ == "__main__":
    main()
