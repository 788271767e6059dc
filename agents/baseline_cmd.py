"""``flexcapture baseline``: run the classical capture mission and write its plots and data.

The mission (``flexcapture_env.mission``): observe the target, plan a trigonometric-spline
approach, track it by computed torque, capture with the hand impedance law, stabilise.
Outputs in ``--out`` (default ``outputs/baseline_<config>``):

* ``fig2_base_displacement.png`` - base x0, y0, theta0 against time (the paper's Fig. 2);
* ``fig3_joint_torques.png`` - joint torques (the paper's Fig. 3);
* ``hand_path.png`` - planned and flown hand path, the handle and the target;
* ``tracking_error.png``, ``tip_deflection.png``;
* ``contact_force.png`` - contact force at the impact and the strain energy of the
  post-capture stabilisation;
* ``timeseries.csv`` (one row per control period), ``contact.csv`` (one row per contact
  substep), ``metrics.json``.
"""
from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

from flexcapture_env import load_config
from flexcapture_env.mission import CaptureMission, Phase

PHASE_COLORS = {Phase.APPROACH: "#e8f0fe", Phase.CAPTURE: "#fde8e8", Phase.STABILISE: "#e8f8e8"}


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
        _plots(mission, result, out)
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


def _shade(ax, h) -> None:
    t, phase = h["t"], h["phase"]
    for p, color in PHASE_COLORS.items():
        mask = phase == p
        if mask.any():
            ax.axvspan(t[mask][0], t[mask][-1], color=color, zorder=0, label=p.name.lower())


def _plots(mission, result, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = result.history
    t, q = h["t"], h["q"]
    robot = mission.plant
    name = mission.config.name

    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, (label, scale, unit) in enumerate([("x0", 1e3, "mm"), ("y0", 1e3, "mm"), ("theta0", 1e3, "mrad")]):
        _shade(ax[i], h)
        ax[i].plot(t, scale * (q[:, i] - q[0, i]), "k")
        ax[i].set_ylabel(f"{label} - {label}(0) [{unit}]")
    ax[0].legend(loc="best", fontsize=8)
    ax[0].set_title(f"{name}: displacement of the base (paper Fig. 2)")
    ax[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / "fig2_base_displacement.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    _shade(ax, h)
    for j in range(robot.n_joints):
        ax.plot(t, h["tau"][:, j], label=f"joint {j + 1}")
    ax.set(title=f"{name}: joint torques (paper Fig. 3)", xlabel="t [s]", ylabel="torque [N m]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig3_joint_torques.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 6))
    plan_t = np.linspace(0, mission.plan.duration_s, 200)
    planned = mission.plan.cartesian_reference(plan_t)[0]
    planned = np.asarray(planned).reshape(-1, 2) if np.ndim(planned) == 2 else np.asarray(planned)
    ax.plot(planned[:, 0], planned[:, 1], "b--", label="planned hand path")
    ax.plot(h["hand"][:, 0], h["hand"][:, 1], "k", label="hand (flown)")
    handle = mission.target.config.handle_position_m
    ax.plot(*handle, "ro", label="handle (capture)")
    tp = h["target_pose"]
    ax.plot(tp[:, 0], tp[:, 1], "r:", label="target centre of mass")
    size = np.asarray(mission.target.config.size_m)
    for k, style, when in ((0, "0.6", "start"), (len(t) - 1, "0.2", "end")):
        qk = q[k]
        pts = np.vstack([qk[:2]] + [robot.link_shape(qk, i) for i in range(robot.n_links)])
        ax.plot(pts[:, 0], pts[:, 1], color=style, lw=1.5, label=f"arm at the {when}")
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * 0.5 * size
        c, s_ = np.cos(tp[k, 2]), np.sin(tp[k, 2])
        box = tp[k, :2] + corners @ np.array([[c, s_], [-s_, c]])
        ax.plot(box[:, 0], box[:, 1], color="r", lw=0.8, alpha=1.0 if k else 0.4)
    ax.set(title=f"{name}: hand path", xlabel="x [m]", ylabel="y [m]")
    ax.axis("equal")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "hand_path.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    _shade(ax, h)
    err = np.hypot(*(h["hand"] - h["hand_reference"]).T)
    ax.semilogy(t, 1e3 * err + 1e-9, "k")
    ax.set(title=f"{name}: hand tracking error |x - x_planned|", xlabel="t [s]", ylabel="[mm]")
    fig.tight_layout()
    fig.savefig(out / "tracking_error.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    _shade(ax, h)
    for i in range(robot.n_links):
        ax.plot(t, 1e3 * q[:, robot.tip_indices(i)[1]], label=f"link {i + 1}")
    ax.set(title=f"{name}: tip transverse deflection v_tip", xlabel="t [s]", ylabel="[mm]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "tip_deflection.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(1, 2, figsize=(12, 4))
    if len(result.contact_t):
        F = np.hypot(*result.contact_force.T)
        ax[0].plot(1e3 * (result.contact_t - result.contact_t[0]), F, "r.-", ms=2)
        ax[0].set(title=f"{name}: contact force at the impact (peak {F.max():.2f} N)",
                  xlabel=f"t - {result.contact_t[0]:.3f} s [ms]", ylabel="|F_h| [N]")
    else:
        ax[0].text(0.5, 0.5, "no contact", ha="center", transform=ax[0].transAxes)
    _shade(ax[1], h)
    ax[1].semilogy(t, h["strain_energy"] + 1e-12, "k")
    ax[1].set(title="strain energy (post-capture stabilisation)", xlabel="t [s]", ylabel="[J]")
    fig.tight_layout()
    fig.savefig(out / "contact_force.png", dpi=110)
    plt.close(fig)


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
