"""Resets of FlexCaptureTumbling-v1 (issue 24, acceptance 1 and 4): does the baseline plan every drawn
target, and what does a reset cost?

``--resets N`` seeded resets (one generator, seed ``--seed``) of the readable ``CaptureTask`` (the
reset the env and the compiled core both run: draw, tracker, plan): the count of draws the
baseline could not plan (a ``RuntimeError``: v1 never redraws), the drawn spins' Kolmogorov-Smirnov
statistic against the registered uniform law beside its 1 % critical value, and the wall time
per reset (median, 99th percentile, worst) in ms and in control periods (10 ms); and the wall time
per re-plan check (``StandoffMission.replan``) at every instant an episode of the drawn target
makes one before its match (every ``REPLAN_CHECK_S``; a re-plan reads the tracker and the plan
only, so the checks run here without stepping the world), the ones that re-planned apart. A
progress bar on stderr.

Run: ``python benchmarks/bench_resets.py --resets 10000`` (~4 min here).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # measure this checkout

from gymnasium.utils import seeding  # noqa: E402

from flexcapture_env.envs.task import CaptureTask, EnvOptions  # noqa: E402
from flexcapture_env.registration import ENV_KWARGS, TUMBLING_SPIN_RATE_RANGE_RAD_S  # noqa: E402
from flexcapture_env.standoff_mission import REPLAN_CHECK_S  # noqa: E402


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--resets", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--env", default="FlexCaptureTumbling-v1")
    args = parser.parse_args(argv)
    if args.resets < 1:
        parser.error("--resets must be >= 1")
    task = CaptureTask(EnvOptions.from_kwargs({"config": "three_link", **ENV_KWARGS[args.env]}))
    task.reset(seeding.np_random(0)[0])  # warm: kernels loaded, caches filled
    rng = seeding.np_random(args.seed)[0]
    times, spins, unplanned, checks, replans = [], [], [], [], []
    for k in range(args.resets):
        start = time.perf_counter()
        try:
            task.reset(rng)
            spins.append(task.params.target_spin_rate_rad_s)
        except RuntimeError as err:
            unplanned.append(str(err))
        times.append(time.perf_counter() - start)
        _time_replans(task.mission, checks, replans)
        if (k + 1) % max(1, args.resets // 50) == 0:
            print(f"\r{k + 1}/{args.resets} resets", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    ms = 1e3 * np.array(times)
    lo, hi = TUMBLING_SPIN_RATE_RANGE_RAD_S
    ks = stats.kstest(np.abs(spins), stats.uniform(loc=lo, scale=hi - lo).cdf).statistic
    period_ms = 1e3 * task.config.mission.control_period_s
    out = {"env": args.env, "resets": args.resets, "unplanned": len(unplanned), "positive_spins": int(np.sum(
        np.array(spins) > 0)), "ks_statistic": float(ks), "ks_critical_1pct": float(stats.kstwo.ppf(0.99, len(spins))),
        "median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max()),
        "median_periods": float(np.median(ms) / period_ms)}
    for name, samples in (("replan_check", checks), ("replan", replans)):
        arr = 1e3 * np.array(samples) if samples else np.full(1, np.nan)
        out.update({f"{name}s": len(samples), f"{name}_median_ms": float(np.median(arr)),
                    f"{name}_p99_ms": float(np.percentile(arr, 99)), f"{name}_max_ms": float(arr.max())})
    print(json.dumps(out, indent=1))
    for message in unplanned[:5]:
        print(message)
    return out


def _time_replans(mission, checks: list, replans: list) -> None:
    """Append the wall time [s] of each re-plan check the episode of ``mission`` makes before its
    match to ``checks``, of those that re-planned also to ``replans`` (none for a mission that
    does not re-plan: v0, or v1's intercept)."""
    if not getattr(mission, "replans_at_all", False):
        return
    k = 1
    while k * REPLAN_CHECK_S < mission.match.start_s:  # the check instants (multiples of the period)
        t = k * REPLAN_CHECK_S
        if mission.replan_due(t):
            start = time.perf_counter()
            moved = mission.replan(t)
            elapsed = time.perf_counter() - start
            checks.append(elapsed)
            if moved:
                replans.append(elapsed)
        k += 1


if __name__ == "__main__":
    main()
