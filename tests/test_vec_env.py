"""The SB3 VecEnv over the batched core (agents/vec_env.py) against SB3's own DummyVecEnv.

Known answers: DummyVecEnv over Monitor-wrapped single envs is SB3's reference semantics
(autoreset, terminal_observation, TimeLimit.truncated, seed + rank); robot i of the batched
VecEnv must give the same observations, rewards and dones as env i of it, bitwise (both run
the same compiled core with the same seeds and actions). PPO and SAC must train on it, also
under VecNormalize.
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize  # noqa: E402

from agents.vec_env import BatchedVecEnv  # noqa: E402
from flexcapture_env.registration import register_envs  # noqa: E402

ENV_ID = "FlexCapture-v0"
#: a short episode cap, so that the comparison crosses several autoresets in few steps
MAX_STEPS = 40


def _dummy(n: int, seed: int) -> DummyVecEnv:
    register_envs()
    venv = DummyVecEnv([lambda: Monitor(gym.make(ENV_ID, max_episode_steps=MAX_STEPS)) for _ in range(n)])
    venv.seed(seed)
    return venv


def test_batched_vec_env_equals_dummy_vec_env() -> None:
    register_envs()
    n, seed, steps = 3, 7, 100
    batched = BatchedVecEnv(ENV_ID, n, max_episode_steps=MAX_STEPS)
    batched.seed(seed)
    dummy = _dummy(n, seed)
    ob, od = batched.reset(), dummy.reset()
    assert ob.tobytes() == od.tobytes()
    rng = np.random.default_rng(0)
    n_done = 0
    for _ in range(steps):
        a = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        ob, rb, db, ib = batched.step(a)
        od, rd, dd, idd = dummy.step(a)
        assert ob.tobytes() == od.tobytes() and rb.tobytes() == rd.astype(np.float32).tobytes()
        assert np.array_equal(db, dd)
        for i in np.flatnonzero(dd):
            n_done += 1
            assert ib[i]["terminal_observation"].tobytes() == idd[i]["terminal_observation"].tobytes()
            assert ib[i]["TimeLimit.truncated"] == idd[i]["TimeLimit.truncated"]
    assert n_done >= n  # every robot crossed an episode end (MAX_STEPS)
    batched.close()
    dummy.close()


def test_end_infos_carry_success_and_metrics() -> None:
    """A whole zero-residual episode: is_success and the metrics at its end, Monitor's episode
    statistics through VecMonitor."""
    register_envs()
    venv = VecMonitor(BatchedVecEnv(ENV_ID, 2, env_kwargs={"randomize": False}))
    venv.seed(0)
    venv.reset()
    for _ in range(2000):
        _, _, dones, infos = venv.step(np.zeros((2, 3), dtype=np.float32))
        if dones.any():
            break
    info = infos[int(np.flatnonzero(dones)[0])]
    assert info["is_success"] is True or info["is_success"] == np.True_
    assert info["peak_impact_force_N"] > 0 and "episode" in info and info["episode"]["l"] > 100
    venv.close()


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_sb3_trains_on_the_batched_vec_env(algo: str) -> None:
    """PPO and SAC learn a few hundred steps on 4 robots, SAC under VecNormalize."""
    import torch
    from stable_baselines3 import PPO, SAC

    torch.set_num_threads(1)
    register_envs()
    venv = VecMonitor(BatchedVecEnv(ENV_ID, 4, max_episode_steps=MAX_STEPS))
    if algo == "ppo":
        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    else:
        venv = VecNormalize(venv)
        model = SAC("MlpPolicy", venv, learning_starts=64, batch_size=32, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (4, 3) and np.all(np.isfinite(action))
    venv.close()
