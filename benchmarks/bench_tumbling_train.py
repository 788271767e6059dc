"""Residual PPO's training speed on ``FlexCaptureTumbling-v0`` against ``-v1``, both in one run
(issue 24, acceptance 4: v1 at least 1.5x v0's env steps/s).

Each round trains the README's tumbling residual (``configs/agents/ppo_tumbling.yaml``: 64
batched envs, 256 steps per env and rollout, the fast spins 50-100 deg/s, ``residual_scale`` 0.3,
the impact peak's weight 100, gSDE) with ``flexcapture train`` for ``--steps`` env steps on v0,
then on v1, no evaluation or checkpoint, in fresh processes (one torch thread each, the default),
and reads the steps and the wall time of ``learn`` from each run's ``run.json``. Every step of
training counts, rollouts (the physics, the resets and their planning, the episode ends) and the
PPO updates alike. ``--rounds`` repeats the pair; the medians and the ratio of the medians are
printed and written as JSON to ``--out``/``bench_tumbling_train.json``.

Run: ``python benchmarks/bench_tumbling_train.py --steps 327680 --rounds 1`` (~4 min here).
The kernels should be compiled first (``flexcapture compile``); timings on a shared machine are
noisy, the ratio within one run is what this measures.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ENVS = ("FlexCaptureTumbling-v0", "FlexCaptureTumbling-v1")
#: the README's tumbling residual (``docs/results.md``), without its evaluations and checkpoints
TRAIN_ARGS = ["--algo", "ppo", "--hyperparams", str(REPO / "configs" / "agents" / "ppo_tumbling.yaml"),
              "--seed", "0", "--n-envs", "64", "--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress-bar",
              "--params", "use_sde:true", "sde_sample_freq:16",
              "--env-kwargs", "residual_scale:0.3", 'reward_weights:{"impact_peak": 100}',
              "target_spin_rate_range_rad_s:[0.8726646259971648, 1.7453292519943295]"]


def steps_per_second(env_id: str, steps: int, out: Path) -> float:
    """Env steps per second of one ``flexcapture train`` run of ``steps`` steps on ``env_id``."""
    run_dir = out / env_id
    command = [sys.executable, "-m", "agents.cli", "train", "--env", env_id, "--timesteps", str(steps),
               "--out", str(run_dir), *TRAIN_ARGS]
    subprocess.run(command, cwd=REPO, check=True, stdout=subprocess.DEVNULL)
    run = json.loads((run_dir / "run.json").read_text())
    return float(run["num_timesteps"]) / float(run["wall_time_s"])


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=327_680, help="env steps per training run (default: 20 "
                        "rollouts of 64 x 256)")
    parser.add_argument("--rounds", type=int, default=1, help="v0-then-v1 pairs (default 1)")
    parser.add_argument("--out", type=Path, default=None, help="where the runs and the JSON go (default: a "
                        "temporary directory, the JSON printed only)")
    args = parser.parse_args(argv)
    if args.steps < 64 * 256 or args.rounds < 1:
        parser.error("--steps must be at least one rollout (16384) and --rounds >= 1")
    rates: dict[str, list[float]] = {env_id: [] for env_id in ENVS}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) if args.out is None else args.out
        for k in range(args.rounds):
            for env_id in ENVS:
                rates[env_id].append(steps_per_second(env_id, args.steps, out / f"round{k}"))
                print(f"round {k + 1}/{args.rounds} {env_id}: {rates[env_id][-1]:,.0f} env steps/s",
                      file=sys.stderr, flush=True)
    medians = {env_id: float(np.median(r)) for env_id, r in rates.items()}
    result = {"steps": args.steps, "rounds": args.rounds, "env_steps_per_s": rates, "median": medians,
              "ratio_v1_over_v0": medians[ENVS[1]] / medians[ENVS[0]]}
    print(json.dumps(result, indent=1))
    if args.out is not None:
        (args.out / "bench_tumbling_train.json").write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
