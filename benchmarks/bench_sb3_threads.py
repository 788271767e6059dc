"""PPO training speed on ``FlexCapture-v0`` with torch's default thread count vs one thread.

Plain Stable-Baselines3 uses torch's default intra-op thread count (the number of cores). The
networks here are small MLPs, so on a small (2-core), loaded machine the threads mostly wait on
each other; ``torch.set_num_threads(1)`` is several times faster (``flexcapture`` uses 1 by
default, ``--threads``). This script measures it, both ways in one run: a fresh default PPO
(``MlpPolicy``, SB3's default hyperparameters: 2048-step rollouts, 10 epochs of 64-sample
minibatches) learns ``--steps`` (5,000) environment steps of one ``FlexCapture-v0`` env, first
with the default thread count and then with one thread, after a short warm-up that loads the
numba kernels. Prints environment steps per second of ``model.learn`` and the ratio.

Run: ``python benchmarks/bench_sb3_threads.py [--steps 5000]``. Timings on a shared machine are
noisy; the ratio within one run is what this measures.
"""
from __future__ import annotations

import argparse
import time

#: steps of the untimed warm-up (numba kernels load from the cache / compile on first use)
WARMUP_STEPS = 64


def learn_rate(threads: int, steps: int, seed: int = 0) -> float:
    """Environment steps per second of a fresh PPO's ``learn(steps)`` with ``threads`` torch threads."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(threads)
    env = gym.make("flexcapture_env:FlexCapture-v0")
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    env.close()
    return model.num_timesteps / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="environment steps per measurement (default 5000)")
    args = parser.parse_args()
    import gymnasium as gym
    import torch

    default = torch.get_num_threads()
    env = gym.make("flexcapture_env:FlexCapture-v0")
    env.reset(seed=0)
    for _ in range(WARMUP_STEPS):
        env.step(env.action_space.sample() * 0)
    env.close()
    rates = {}
    for threads in (default, 1):
        rates[threads] = learn_rate(threads, args.steps)
        print(f"PPO {args.steps} steps, torch threads {threads}{' (default)' if threads == default else ''}: "
              f"{rates[threads]:.0f} steps/s", flush=True)
    print(f"one thread is {rates[1] / rates[default]:.1f}x the default ({default} threads)")


if __name__ == "__main__":
    main()
