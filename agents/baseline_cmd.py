"""``flexcapture baseline``: run the classical capture mission and write its plots and data.

The mission (``flexcapture_env.mission``): observe the target, plan a trigonometric-spline
approach, track it by computed torque, capture with the hand impedance law, stabilise.
Outputs in ``--out`` (default ``outputs/baseline_<config>``):

* ``fig2_base_displacement.png`` - base x0, y0, theta0 against time (the paper's Fig. 2);
* ``fig3_joint_torques.png`` - joint torques (the paper's Fig. 3), whole mission and approach;
* ``hand_path.png`` - the scene (base, arm, target with its handle stem and centre of mass),
  a zoom on the planned and flown hand path, and the hand's deviation from the plan [um];
* ``tracking_error.png`` - |x - x_planned| of the hand (after the grasp: the plan's designed
  overlap into the handle, drawn apart), ``tip_deflection.png``;
* ``contact_force.png`` - contact force at the impact and the strain energy of the
  post-capture stabilisation (from the grasp on);
* ``timeseries.csv`` (one row per control period), ``contact.csv`` (one row per contact
  substep), ``metrics.json``.
"""
from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

from flexcapture_env import load_config
from flexcapture_env.mission import CaptureMission


def run(config: str, out: Path | None, capture_controller: str | None = None, plots: bool = True) -> dict:
    overrides = {"mission": {"capture_controller": capture_controller}} if capture_controller else None
    cfg = load_config(config, overrides=overrides)
    start = time.perf_counter()
    mission = CaptureMission(cfg)
    result = mission.run()
    wall = time.perf_counter() - start
    out = Path(out) if out is not None else Path("outputs") / f"baseline_{cfg.name}"
    out.mkdir(parents=True, exist_ok=True)
    summary = {"config": cfg.name, "success": result.success, "failure": result.failure,
               "capture_controller": cfg.mission.capture_controller, "wall_time_s": wall, **result.metrics}
    (out / "metrics.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    _write_csv(mission, result, out)
    if plots:
        from agents.plots import write_all  # matplotlib only when plotting

        write_all(mission, result, out)
    summary["out"] = str(out)
    return summary


def _write_csv(mission, result, out: Path) -> None:
    h = result.history
    robot = mission.plant
    names = (["t_s", "phase"] + [f"q{i}" for i in range(robot.n_dof)] + [f"qd{i}" for i in range(robot.n_dof)]
             + [f"tau{i}_Nm" for i in range(robot.n_joints)] + ["Fx_N", "Fy_N", "hand_x_m", "hand_y_m",
                                                               "hand_ref_x_m", "hand_ref_y_m", "strain_energy_J"])
    with open(out / "timeseries.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for k in range(len(h["t"])):
            w.writerow([h["t"][k], h["phase"][k], *h["q"][k][: robot.n_dof], *h["qd"][k][: robot.n_dof], *h["tau"][k],
                        *h["contact_force"][k], *h["hand"][k], *h["hand_reference"][k], h["strain_energy"][k]])
    with open(out / "contact.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "Fx_N", "Fy_N"])
        for t, F in zip(result.contact_t, result.contact_force):
            w.writerow([t, *F])


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("baseline", help="run the classical capture mission, write plots and CSV",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="three_link", help="config name or YAML path (default: three_link)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default: outputs/baseline_<config>)")
    p.add_argument("--capture-controller", choices=("impedance", "computed_torque"), default=None,
                   help="override mission.capture_controller")
    p.set_defaults(func=lambda a: _print(run(a.config, a.out, a.capture_controller)))


def _print(summary: dict) -> int:
    width = max(len(k) for k in summary)
    for k, v in summary.items():
        print(f"{k:<{width}}  {v:.6g}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    return 0 if summary["success"] else 1
