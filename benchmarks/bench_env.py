"""Environment throughput, and the baseline's success rate under the default randomisation.

Default mode (issue 5, acceptance 5), all in one run, single process:

* ``FlexCapture-v0`` single env through ``gym.make`` (all default wrappers), zero residual:
  env steps per second of ``step()`` over a fixed window (the first ``WINDOW`` steps after a
  reset, the approach), over whole episodes (contact and stabilisation cost more per step), and
  over whole episodes including ``reset()`` (which plans the approach);
* the native vector env (``FlexCaptureVectorEnv``) at 1, 16 and 256 robots: robot-steps per
  second (robots x vector steps / time of ``step()``) over the same window, and the reset time;
  gymnasium's ``SyncVectorEnv`` of the same env at 16 robots for comparison;
* the native vector env at 256 robots sharded over one worker process per core (``num_workers``);
* ``Reacher-v5`` (MuJoCo) through ``gym.make``, random actions: the yardstick.

``--success-rate`` (acceptance 4): ``--episodes`` (100) seeded episodes of ``FlexCapture-v0``
with default kwargs, once with zero residual actions and once with uniform random residuals of
full scale (a ~ U[-1, 1]^n every step, seeded), printing both success rates, the failure
codes, the mean of each reward term per episode, the mean metrics and the wall time. Seeds
``0 .. episodes-1``; episodes are split over ``--workers`` processes (results do not depend on
the split).

``--physics-step``: the zero-residual baseline's metrics at physics steps of 1, 2, 5 and 10 ms
(``physics_dt_s``) over ``--episodes`` (10) randomised seeds, as the largest relative
difference to 1 ms per metric - the measurement behind the registered step of each id.

Run: ``python benchmarks/bench_env.py`` / ``... --success-rate`` / ``... --physics-step``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

# measure the checkout this file lives in (not whatever an editable install points at)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402

from flexcapture_env.registration import register_envs  # noqa: E402

ENV_ID = "FlexCapture-v0"


def _make(**kwargs):
    register_envs()
    return gym.make(f"flexcapture_env:{ENV_ID}", **kwargs)


# ------------------------------------------------------------------------------ throughput
#: steps per robot timed from a reset: the same window of the episode (the approach) for every variant
WINDOW = 50


def bench_single_window(n_episodes: int) -> float:
    """``step()`` rate of the single env over the first WINDOW steps of ``n_episodes`` episodes."""
    env = _make()
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    elapsed = 0.0
    for seed in range(n_episodes):
        env.reset(seed=seed)
        env.step(zero)
        t0 = time.perf_counter()
        for _ in range(WINDOW):
            env.step(zero)
        elapsed += time.perf_counter() - t0
    env.close()
    return n_episodes * WINDOW / elapsed


def bench_single_episodes(n_episodes: int) -> tuple[float, float, float]:
    """Whole zero-residual episodes: ``step()`` rate, the rate including ``reset()``, and the mean
    ``reset()`` time [s] (the free-floating plan of the approach)."""
    env = _make()
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    env.reset(seed=n_episodes)  # first call: numba cache loads
    step_time, steps, reset_time, start = 0.0, 0, 0.0, time.perf_counter()
    for seed in range(n_episodes):
        t0 = time.perf_counter()
        env.reset(seed=seed)
        reset_time += time.perf_counter() - t0
        while True:
            t0 = time.perf_counter()
            _, _, term, trunc, _ = env.step(zero)
            step_time += time.perf_counter() - t0
            steps += 1
            if term or trunc:
                break
    total = time.perf_counter() - start
    env.close()
    return steps / step_time, steps / total, reset_time / n_episodes


def bench_vector(num_envs: int, mode: str = "vector_entry_point", **kwargs) -> tuple[float, float]:
    """Robot-steps per second over the first WINDOW steps of every robot, and the reset time [s]."""
    register_envs()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make_vec(f"flexcapture_env:{ENV_ID}", num_envs=num_envs, vectorization_mode=mode, **kwargs)
    t0 = time.perf_counter()
    env.reset(seed=0)
    reset_s = time.perf_counter() - t0
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    env.step(zero)
    start = time.perf_counter()
    for _ in range(WINDOW):
        env.step(zero)
    elapsed = time.perf_counter() - start
    env.close()
    return num_envs * WINDOW / elapsed, reset_s


def bench_reacher(n_steps: int) -> float:
    env = gym.make("Reacher-v5")
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1000)]
    start = time.perf_counter()
    for k in range(n_steps):
        _, _, term, trunc, _ = env.step(actions[k % 1000])
        if term or trunc:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return n_steps / elapsed


def throughput(quick: bool) -> None:
    print(f"{ENV_ID} throughput, zero residual; windows of {WINDOW} steps per robot from a reset "
          f"(os.cpu_count() = {os.cpu_count()})")
    reacher = bench_reacher(5000 if quick else 20000)
    window = bench_single_window(4 if quick else 16)
    episode_rate, with_resets, reset_single_s = bench_single_episodes(1 if quick else 3)
    rows = [("Reacher-v5 (gym.make, MuJoCo)", reacher, "env steps/s", ""),
            (f"{ENV_ID} single env step(), gym.make", window, "env steps/s", "window"),
            (f"{ENV_ID} single env step(), whole episodes", episode_rate, "env steps/s", ""),
            (f"{ENV_ID} single env, whole episodes + reset", with_resets, "env steps/s",
             f"reset {reset_single_s * 1e3:.0f} ms")]
    vec = {}
    for n in (1, 16, 256):
        vec[n], reset_s = bench_vector(n)
        rows.append((f"native vector env, {n} robots", vec[n], "robot-steps/s", f"window; reset {reset_s:.1f} s"))
    sync16, reset_s = bench_vector(16, mode="sync")
    rows.append(("gymnasium SyncVectorEnv, 16 robots", sync16, "robot-steps/s", f"window; reset {reset_s:.1f} s"))
    workers = max(1, min(os.cpu_count() or 1, 8))
    if workers > 1:
        multi, reset_s = bench_vector(256, num_workers=workers)
        rows.append((f"native vector env, 256 robots, {workers} workers", multi, "robot-steps/s",
                     f"window; reset {reset_s:.1f} s"))
    for name, value, unit, note in rows:
        print(f"  {name:<46s} {value:9.0f} {unit:<14s} {note}")
    print(f"  single env / Reacher-v5                = {window / reacher:.3f}  (target >= 0.5)")
    print(f"  native vector 256 / single env         = {vec[256] / window:.2f}  (target >= 10)")
    print(f"  native vector 16 / SyncVectorEnv 16    = {vec[16] / sync16:.2f}")
    if workers > 1:
        print(f"  vector 256 x {workers} workers / single env     = {multi / window:.2f}")


# ------------------------------------------------------------------------------ success rate
def run_episode(args: tuple[int, str]) -> dict:
    seed, policy = args
    env = _make()
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(10_000 + seed)
    n = env.action_space.shape[0]
    terms: dict[str, float] = {}
    total, steps = 0.0, 0
    while True:
        a = np.zeros(n, dtype=np.float32) if policy == "zero" else rng.uniform(-1, 1, n).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        total += r
        steps += 1
        for k, v in info["reward_terms"].items():
            terms[k] = terms.get(k, 0.0) + v
        if term or trunc:
            break
    env.close()
    keys = ("peak_impact_force_N", "max_base_attitude_dev_rad", "base_position_drift_m", "tracking_rms_m",
            "residual_vibration_J", "capture_time_s")
    return {"seed": seed, "success": bool(info.get("is_success", False)), "failure": info.get("failure"),
            "return": total, "steps": steps, "terms": terms, "metrics": {k: info.get(k, np.nan) for k in keys}}


def success_rate(episodes: int, workers: int) -> None:
    print(f"{ENV_ID}, default kwargs, {episodes} seeded episodes per policy, {workers} worker process(es)")
    for policy in ("zero", "random"):
        start = time.perf_counter()
        jobs = [(s, policy) for s in range(episodes)]
        if workers > 1:
            with ProcessPoolExecutor(workers) as pool:
                results = list(pool.map(run_episode, jobs, chunksize=1))
        else:
            results = [run_episode(j) for j in jobs]
        wall = time.perf_counter() - start
        ok = sum(r["success"] for r in results)
        failures: dict[str, int] = {}
        for r in results:
            if not r["success"]:
                failures[str(r["failure"])] = failures.get(str(r["failure"]), 0) + 1
        label = "zero residual" if policy == "zero" else "uniform random residual, full scale"
        print(f"\n[{label}] success {ok}/{episodes} = {100.0 * ok / episodes:.0f} %   wall {wall:.1f} s")
        print(f"  failures: {failures or 'none'}")
        print(f"  mean return {np.mean([r['return'] for r in results]):+.3f}, mean length "
              f"{np.mean([r['steps'] for r in results]):.0f} steps")
        names = list(results[0]["terms"])
        print("  mean reward terms per episode: " + ", ".join(
            f"{k} {np.mean([r['terms'][k] for r in results]):+.4f}" for k in names))
        metric_names = list(results[0]["metrics"])
        print("  mean metrics: " + ", ".join(
            f"{k} {np.nanmean([r['metrics'][k] for r in results]):.4g}" for k in metric_names))


# ------------------------------------------------------------------------------ physics step
STEP_METRICS = ("is_success", "peak_impact_force_N", "max_base_attitude_dev_rad", "base_position_drift_m",
                "tracking_rms_m", "residual_vibration_J", "capture_time_s", "control_effort_N2m2s")


def _step_study_episode(args: tuple[str, float, int]) -> list[float]:
    env_id, dt, seed = args
    register_envs()
    env = gym.make(f"flexcapture_env:{env_id}", physics_dt_s=dt)
    env.reset(seed=seed)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    while True:
        _, _, term, trunc, info = env.step(zero)
        if term or trunc:
            break
    env.close()
    return [float(info[k]) for k in STEP_METRICS]


def physics_step(episodes: int, workers: int) -> None:
    """Zero-residual metrics at physics steps 1, 2, 5, 10 ms against 1 ms, seeds 0..episodes-1."""
    for env_id, steps in ((ENV_ID, (0.001, 0.002, 0.005, 0.01)), ("FlexCapturePaper-v0", (0.001, 0.002))):
        print(f"\n{env_id}: zero residual, {episodes} randomised seeds; max relative difference to 1 ms "
              f"over the seeds, per metric")
        results = {}
        for dt in steps:
            jobs = [(env_id, dt, s) for s in range(episodes)]
            start = time.perf_counter()
            with ProcessPoolExecutor(workers) as pool:
                results[dt] = np.array(list(pool.map(_step_study_episode, jobs, chunksize=1)))
            print(f"  physics step {1e3 * dt:4.0f} ms: success {int(results[dt][:, 0].sum())}/{episodes}, "
                  f"wall {time.perf_counter() - start:.1f} s")
        ref = results[steps[0]]
        print("  " + " " * 10 + "".join(f"{k[:18]:>20s}" for k in STEP_METRICS[1:]))
        for dt in steps[1:]:
            rel = np.abs(results[dt][:, 1:] - ref[:, 1:]) / np.maximum(np.abs(ref[:, 1:]), 1e-300)
            print(f"  {1e3 * dt:5.0f} ms " + "".join(f"{100 * v:19.3f}%" for v in np.nanmax(rel, axis=0)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--success-rate", action="store_true", help="run the success-rate study instead")
    parser.add_argument("--physics-step", action="store_true",
                        help="compare the zero-residual metrics at physics steps 1-10 ms instead")
    parser.add_argument("--episodes", type=int, default=None, help="100 (success rate) / 10 (physics step)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="shorter throughput runs")
    args = parser.parse_args()
    if args.success_rate:
        success_rate(args.episodes or 100, args.workers)
    elif args.physics_step:
        physics_step(args.episodes or 10, args.workers)
    else:
        throughput(args.quick)


if __name__ == "__main__":
    main()
