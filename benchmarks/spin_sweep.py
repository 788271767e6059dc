"""The computed-torque baseline against a spinning (and drifting) target: the curve over spin rate.

For each spin rate, ``--episodes`` seeded episodes of ``FlexCapture-v0`` (zero residual, the id's
default randomisation of handle position, target mass and model error) with the target's spin
fixed by the reset options at that magnitude, its sign alternating over the seeds (even seeds
+, odd seeds -), and an optional drift velocity. Writes ``<out>/spin_sweep.csv`` (one row per
spin rate: success rate, failure counts, median / max peak impact force, median residual
vibration, median max tip deflection) and ``<out>/spin_sweep.png`` (success rate, peak impact
force and residual vibration against the spin rate), and prints the table.

Episodes the baseline gives up on before they start (``CaptureMission``: no intercept, or the
predicted handle out of reach) count as failures ``gave_up``.

Run: ``python benchmarks/spin_sweep.py`` (0 .. 10 deg/s, 20 seeds each, ~1 min here);
``--spins-deg-s 0 0.5 1 2 --episodes 100 --velocity 0.001,0 --out outputs/spin_sweep``.
"""
from __future__ import annotations

import argparse
import csv
import sys
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # measure this checkout

import gymnasium as gym  # noqa: E402

from agents.baseline_cmd import parse_velocity  # noqa: E402
from flexcapture_env.registration import register_envs  # noqa: E402

DEFAULT_SPINS_DEG_S = (0.0, 1.0, 2.0, 2.9, 4.0, 5.0, 6.0, 8.0, 10.0)
#: an episode the baseline refuses to start (no intercept, or the predicted handle out of reach)
GAVE_UP = "gave_up"


def episode(env, seed: int, spin_rad_s: float, velocity_m_s: tuple[float, float]) -> dict:
    """One zero-residual episode: the seed's randomised episode with the target's motion fixed."""
    env.reset(seed=seed)
    options = {**env.unwrapped.episode_parameters.as_dict(), "target_velocity_m_s": velocity_m_s,
               "target_spin_rate_rad_s": spin_rad_s}
    try:
        env.reset(seed=seed, options=options)
    except ValueError as err:  # the baseline gives up before it starts: no intercept, out of reach
        return {"failure": GAVE_UP, "is_success": False, "peak_impact_force_N": 0.0,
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


def sweep(spins_deg_s, episodes: int, velocity_m_s, out: Path) -> list[dict]:
    register_envs()
    env = gym.make("flexcapture_env:FlexCapture-v0")
    rows = []
    for deg in spins_deg_s:
        w = float(np.deg2rad(deg))
        infos = [episode(env, s, w if s % 2 == 0 else -w, velocity_m_s) for s in range(episodes)]
        endings = Counter(i["failure"] or "success" for i in infos)
        peaks = np.array([i["peak_impact_force_N"] for i in infos])
        vib = np.array([i["residual_vibration_J"] for i in infos])
        rows.append({"spin_deg_s": deg, "spin_rad_s": w, "episodes": episodes,
                     "success_rate": sum(i["is_success"] for i in infos) / episodes,
                     "endings": ";".join(f"{k}:{v}" for k, v in sorted(endings.items())),
                     "peak_impact_force_median_N": float(np.median(peaks)),
                     "peak_impact_force_max_N": float(np.max(peaks)),
                     "residual_vibration_median_J": float(np.nanmedian(vib)) if np.isfinite(vib).any() else np.nan,
                     "max_tip_deflection_median_m": float(np.median([i["max_tip_deflection_m"] for i in infos]))})
        r = rows[-1]
        print(f"  {deg:5.2f} deg/s: success {100 * r['success_rate']:5.1f} % ({r['endings']}), peak force median "
              f"{r['peak_impact_force_median_N']:.2f} N, max tip deflection median "
              f"{1e3 * r['max_tip_deflection_median_m']:.3f} mm", flush=True)
    env.close()
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "spin_sweep.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    plot(rows, velocity_m_s, out / "spin_sweep.png")
    return rows


def plot(rows: list[dict], velocity_m_s, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spin = [r["spin_deg_s"] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    axes[0].plot(spin, [100 * r["success_rate"] for r in rows], "o-")
    axes[0].set_ylabel("capture success [%]")
    axes[0].set_ylim(-5, 105)
    axes[1].plot(spin, [r["peak_impact_force_median_N"] for r in rows], "o-", label="median")
    axes[1].plot(spin, [r["peak_impact_force_max_N"] for r in rows], "s--", label="max")
    axes[1].set_ylabel("peak impact force [N]")
    axes[1].legend()
    axes[2].semilogy(spin, [r["residual_vibration_median_J"] for r in rows], "o-")
    axes[2].set_ylabel("residual vibration, median [J]\n(captured episodes: strain energy, last second)")
    for ax in axes:
        ax.set_xlabel("target spin rate [deg/s]")
        ax.grid(alpha=0.3)
    fig.suptitle(f"computed-torque baseline vs target spin (FlexCapture-v0, {rows[0]['episodes']} seeds per rate, "
                 f"drift {velocity_m_s[0]:g}, {velocity_m_s[1]:g} m/s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spins-deg-s", type=float, nargs="+", default=list(DEFAULT_SPINS_DEG_S))
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--velocity", type=parse_velocity, default=(0.0, 0.0),
                        help="the target's drift velocity VX,VY [m/s]")
    parser.add_argument("--out", type=Path, default=Path("outputs/spin_sweep"))
    args = parser.parse_args()
    vx, vy = args.velocity
    if args.episodes < 1 or any(s < 0 for s in args.spins_deg_s):
        parser.error("--episodes must be >= 1 and the spin rates >= 0 (the sign alternates over the seeds)")
    print(f"FlexCapture-v0 zero-residual baseline, {args.episodes} seeds per spin rate (sign alternating), "
          f"drift ({vx:g}, {vy:g}) m/s")
    sweep(args.spins_deg_s, args.episodes, (vx, vy), args.out)
    print(f"wrote {args.out / 'spin_sweep.csv'} and {args.out / 'spin_sweep.png'}")


if __name__ == "__main__":
    main()
