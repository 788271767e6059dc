"""The computed-torque baseline against a spinning, drifting target: the curve over spin rate, and
the tumbling task's own episodes.

Sweep: for each spin rate, ``--episodes`` seeded episodes of ``--env`` (default
``FlexCaptureTumbling-v0``; zero residual, the id's randomisation of handle position, target
mass, model error and drift) with the target's spin magnitude fixed by the reset options, its
sign alternating over the seeds (even seeds +, odd seeds -); ``--velocity VX,VY`` fixes the drift
too. Writes ``<out>/spin_sweep.csv`` (one row per spin rate: success rate, endings, median / max
peak impact force, median max base attitude deviation, median residual vibration, median max tip
deflection) and ``<out>/spin_sweep.png`` (those against the spin rate), and prints the table.

Task (``--task-episodes N``): the id's own episodes, seeds 0..N-1, as drawn (spin magnitude
uniform over the id's range): ``<out>/task_episodes.csv`` (one row per episode) and the summary
``<out>/task.json``: the success rate over all, in the lowest and the top tenth of the spin range,
the medians of the metrics, and the median max tip deflection of the top tenth against that of
the static task (``FlexCapture-v0``'s episodes of the same seeds).

Episodes the baseline gives up on before they start (``CaptureMission``: no intercept within
reach) count as failures ``gave_up`` in the sweep; the env itself redraws such a target, so the
task's episodes are all planned ones.

Run: ``python benchmarks/spin_sweep.py --task-episodes 100`` (0 .. 100 deg/s, 40 seeds each, ~6 min
here); ``--env FlexCapture-v0 --spins-deg-s 0 0.5 1 2 --episodes 20 --velocity 0.001,0``.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # measure this checkout

import gymnasium as gym  # noqa: E402

from agents.baseline_cmd import parse_velocity  # noqa: E402
from flexcapture_env.registration import register_envs  # noqa: E402

DEFAULT_ENV = "FlexCaptureTumbling-v0"
#: the static task the tip deflection is compared with
STATIC_ENV = "FlexCapture-v0"
DEFAULT_SPINS_DEG_S = (0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0)
#: an episode the baseline refuses to start (no intercept within reach)
GAVE_UP = "gave_up"
#: the task summary's bands: the lowest and the top tenth of the spin range
TENTH = 0.1
METRICS = ("peak_impact_force_N", "max_base_attitude_dev_rad", "residual_vibration_J", "max_tip_deflection_m")


def run_episode(env, seed: int, options: dict | None = None) -> dict:
    """One zero-residual episode (``options`` fix the reset); the env's end-of-episode info plus
    the largest transverse tip deflection of any link over the episode [m]."""
    try:
        env.reset(seed=seed, options=options)
    except ValueError as err:  # the baseline gives up before it starts: no intercept within reach
        return {"failure": GAVE_UP, "is_success": False, "peak_impact_force_N": 0.0, "max_base_attitude_dev_rad": 0.0,
                "residual_vibration_J": float("nan"), "max_tip_deflection_m": 0.0, "detail": str(err)}
    u = env.unwrapped
    plant = u.mission.plant
    tips = [plant.tip_indices(k)[1] for k in range(plant.params.n_links)]  # transverse tip coordinates
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    max_tip = 0.0
    while True:
        _, _, terminated, truncated, info = env.step(zero)
        q = u.mission.world.q  # synced from the core
        max_tip = max(max_tip, float(np.max(np.abs(q[tips]))))
        if terminated or truncated:
            return {**info, "max_tip_deflection_m": max_tip}


def fixed_spin_episode(env, seed: int, spin_rad_s: float, velocity_m_s) -> dict:
    """The seed's randomised episode with the target's spin (and, if given, drift) fixed."""
    env.reset(seed=seed)
    options = {**env.unwrapped.episode_parameters.as_dict(), "target_spin_rate_rad_s": spin_rad_s}
    if velocity_m_s is not None:
        options["target_velocity_m_s"] = velocity_m_s
    return run_episode(env, seed, options)


def write_csv(path: Path, rows: list[dict]) -> None:
    """``rows`` (dicts with the same keys) as a CSV file with a header, its folder made if need be."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _medians(infos: list[dict]) -> dict:
    return {f"{k}_median": float(np.nanmedian([i[k] for i in infos])) if any(np.isfinite(i[k]) for i in infos)
            else float("nan") for k in METRICS}


def sweep(env_id: str, spins_deg_s, episodes: int, velocity_m_s, out: Path) -> list[dict]:
    env = gym.make(f"flexcapture_env:{env_id}")
    rows = []
    for deg in spins_deg_s:
        w = float(np.deg2rad(deg))
        infos = [fixed_spin_episode(env, s, w if s % 2 == 0 else -w, velocity_m_s) for s in range(episodes)]
        endings = Counter(i["failure"] or "success" for i in infos)
        peaks = np.array([i["peak_impact_force_N"] for i in infos])
        rows.append({"spin_deg_s": deg, "spin_rad_s": w, "episodes": episodes,
                     "success_rate": sum(i["is_success"] for i in infos) / episodes,
                     "endings": ";".join(f"{k}:{v}" for k, v in sorted(endings.items())),
                     "peak_impact_force_max_N": float(np.max(peaks)), **_medians(infos)})
        r = rows[-1]
        print(f"  {deg:5.2f} deg/s: success {100 * r['success_rate']:5.1f} % ({r['endings']}), peak force median "
              f"{r['peak_impact_force_N_median']:.2f} N, max tip deflection median "
              f"{1e3 * r['max_tip_deflection_m_median']:.2f} mm", flush=True)
    env.close()
    write_csv(out / "spin_sweep.csv", rows)
    plot(rows, env_id, velocity_m_s, out / "spin_sweep.png")
    return rows


def task(env_id: str, episodes: int, out: Path, static_tip_m: float | None) -> dict:
    """The id's own seeded episodes and their summary (module docstring)."""
    env = gym.make(f"flexcapture_env:{env_id}")
    lo, hi = env.unwrapped.options.ranges().target_spin_rate_range_rad_s
    rows = []
    for seed in range(episodes):
        info = run_episode(env, seed)
        p = info["episode_parameters"]
        vx, vy = p["target_velocity_m_s"]
        rows.append({"seed": seed, "spin_rad_s": p["target_spin_rate_rad_s"], "velocity_x_m_s": vx,
                     "velocity_y_m_s": vy,
                     "success": bool(info["is_success"]),
                     "failure": info["failure"] or "", **{k: info[k] for k in METRICS}})
    env.close()
    write_csv(out / "task_episodes.csv", rows)
    spin = np.abs([r["spin_rad_s"] for r in rows])
    band = TENTH * (hi - lo)

    def summary(sel) -> dict:
        chosen = [r for r, keep in zip(rows, sel) if keep]
        if not chosen:
            return {"episodes": 0}
        return {"episodes": len(chosen), "success_rate": float(np.mean([r["success"] for r in chosen])),
                "endings": dict(Counter(r["failure"] or "success" for r in chosen)), **_medians(chosen)}

    result = {"env": env_id, "episodes": episodes, "seeds": [0, episodes - 1], "spin_range_rad_s": [lo, hi],
              "all": summary([True] * len(rows)), "lowest_tenth": summary(spin <= lo + band),
              "top_tenth": summary(spin >= hi - band)}
    if static_tip_m:
        result["static_max_tip_deflection_m_median"] = static_tip_m
        top = result["top_tenth"].get("max_tip_deflection_m_median")
        result["top_tenth_tip_deflection_over_static"] = top / static_tip_m if top is not None else None
    (out / "task.json").write_text(json.dumps(result, indent=2))
    for name in ("all", "lowest_tenth", "top_tenth"):
        r = result[name]
        if r["episodes"]:
            print(f"  {name:>12}: {r['episodes']:3d} episodes, success {100 * r['success_rate']:5.1f} % "
                  f"{r['endings']}, "
                  f"median peak {r['peak_impact_force_N_median']:.2f} N, attitude "
                  f"{1e3 * r['max_base_attitude_dev_rad_median']:.2f} mrad, vibration "
                  f"{r['residual_vibration_J_median']:.3g} J, tip {1e3 * r['max_tip_deflection_m_median']:.2f} mm")
    if static_tip_m:
        ratio = result["top_tenth_tip_deflection_over_static"]
        print(f"  the top tenth's median max tip deflection over the static task's: {ratio:.1f}" if ratio else
              "  no episode in the top tenth of the spin range")
    return result


def plot(rows: list[dict], env_id: str, velocity_m_s, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spin = [r["spin_deg_s"] for r in rows]
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.9))
    axes[0].plot(spin, [100 * r["success_rate"] for r in rows], "o-")
    axes[0].set_ylabel("capture success [%]")
    axes[0].set_ylim(-5, 105)
    axes[1].plot(spin, [r["peak_impact_force_N_median"] for r in rows], "o-", label="median")
    axes[1].plot(spin, [r["peak_impact_force_max_N"] for r in rows], "s--", label="max")
    axes[1].set_ylabel("peak impact force [N]")
    axes[1].legend()
    axes[2].plot(spin, [1e3 * r["max_tip_deflection_m_median"] for r in rows], "o-")
    axes[2].set_ylabel("max tip deflection, median [mm]")
    axes[3].semilogy(spin, [r["residual_vibration_J_median"] for r in rows], "o-")
    axes[3].set_ylabel("residual vibration, median [J]\n(captured: strain energy, last second)")
    for ax in axes:
        ax.set_xlabel("target spin rate [deg/s]")
        ax.grid(alpha=0.3)
    drift = "the id's drift" if velocity_m_s is None else f"drift {velocity_m_s[0]:g}, {velocity_m_s[1]:g} m/s"
    fig.suptitle(f"computed-torque baseline vs target spin ({env_id}, {rows[0]['episodes']} seeds per rate, "
                 f"sign alternating, {drift})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default=DEFAULT_ENV, help=f"env id (default {DEFAULT_ENV})")
    parser.add_argument("--spins-deg-s", type=float, nargs="+", default=list(DEFAULT_SPINS_DEG_S))
    parser.add_argument("--episodes", type=int, default=40, help="seeds per spin rate (default 40)")
    parser.add_argument("--velocity", type=parse_velocity, default=None,
                        help="fix the target's drift velocity VX,VY [m/s] (default: the id's draw)")
    parser.add_argument("--task-episodes", type=int, default=0,
                        help="also run the id's own episodes, seeds 0..N-1, and summarise them (task.json)")
    parser.add_argument("--out", type=Path, default=Path("outputs/spin_sweep"))
    args = parser.parse_args()
    if args.episodes < 1 or args.task_episodes < 0 or any(s < 0 for s in args.spins_deg_s):
        parser.error("--episodes must be >= 1, --task-episodes >= 0 and the spin rates >= 0 (the sign alternates "
                     "over the seeds)")
    register_envs()
    drift = "the id's drift" if args.velocity is None else f"drift ({args.velocity[0]:g}, {args.velocity[1]:g}) m/s"
    print(f"{args.env} zero-residual baseline, {args.episodes} seeds per spin rate (sign alternating), {drift}")
    sweep(args.env, args.spins_deg_s, args.episodes, args.velocity, args.out)
    print(f"wrote {args.out / 'spin_sweep.csv'} and {args.out / 'spin_sweep.png'}")
    if args.task_episodes:
        static = gym.make(f"flexcapture_env:{STATIC_ENV}")
        static_tip = float(np.median([run_episode(static, s)["max_tip_deflection_m"]
                                      for s in range(args.task_episodes)]))
        print(f"{STATIC_ENV} (the static task), seeds 0..{args.task_episodes - 1}: median max tip deflection "
              f"{1e3 * static_tip:.2f} mm")
        print(f"{args.env}: its own episodes, seeds 0..{args.task_episodes - 1}")
        task(args.env, args.task_episodes, args.out, static_tip)
        print(f"wrote {args.out / 'task_episodes.csv'} and {args.out / 'task.json'}")


if __name__ == "__main__":
    main()
