"""``BatchedVecEnv``: a Stable-Baselines3 ``VecEnv`` over the batched compiled core.

SB3 takes its own ``VecEnv``, not a ``gymnasium.vector.VectorEnv``; this class gives it the
native vector env (``FlexCaptureVectorEnv`` on ``envs.batched``: one compiled call steps every
robot per control period) with SB3's conventions:

* autoreset in the same step: the returned observation of an ended robot is its new episode's
  first one, the last one is ``infos[i]["terminal_observation"]``;
* ``infos[i]["TimeLimit.truncated"]`` at a truncation (the mission's time limit or
  ``max_episode_steps``), ``infos[i]["is_success"]`` and the mission metrics at every episode
  end (what ``EvalCallback`` and ``flexcapture evaluate`` read);
* ``seed(s)`` seeds robot i with s + i at the next reset (``DummyVecEnv``'s seeding, so robot i
  sees the episodes of a single env seeded s + i).

Episode statistics (``infos[i]["episode"]``, Monitor CSVs) come from SB3's ``VecMonitor``
wrapped around it (``flexcapture train`` does), as ``Monitor`` gives them to ``DummyVecEnv``.
Per-step diagnostics (reward terms, phase) stay in the gymnasium vector env's infos; SB3 gets
the end-of-episode infos only.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from flexcapture_env.envs.vector_env import FlexCaptureVectorEnv


def _row(info: dict, i: int) -> dict:
    """Robot i's entries of a gymnasium vector info dict (``key`` arrays with ``_key`` masks)."""
    out = {}
    for key, value in info.items():
        if key.startswith("_"):
            continue
        mask = info.get(f"_{key}")
        if mask is not None and not mask[i]:
            continue
        out[key] = _row(value, i) if isinstance(value, dict) else value[i]
    return out


class BatchedVecEnv(VecEnv):
    """``n_envs`` robots of a registered FlexCapture id on the compiled core (module docstring).

    :param env_id: a registered id (``FlexCapture-v0``, ...); its registered kwargs apply.
    :param n_envs: robots.
    :param env_kwargs: kwargs over the registered ones (as ``gym.make``).
    :param max_episode_steps: the step cap (None: the registered one; -1: none).
    """

    def __init__(self, env_id: str, n_envs: int, env_kwargs: dict | None = None,
                 max_episode_steps: int | None = None):
        spec = gym.spec(env_id)
        if spec.vector_entry_point is None or "FlexCaptureVectorEnv" not in str(spec.vector_entry_point):
            raise ValueError(f"{env_id} is not a FlexCapture id: the batched VecEnv needs FlexCaptureVectorEnv; "
                             "use --vec-env dummy or subproc for other envs")
        kwargs = {**spec.kwargs, **(env_kwargs or {})}
        steps = spec.max_episode_steps if max_episode_steps is None else max_episode_steps
        self.venv = FlexCaptureVectorEnv(num_envs=int(n_envs), max_episode_steps=None if steps in (None, -1) else
                                         int(steps), autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, **kwargs)
        self.spec = spec
        self.render_mode = None
        super().__init__(int(n_envs), self.venv.single_observation_space, self.venv.single_action_space)
        self._actions: np.ndarray | None = None

    # ---------------------------------------------------------------- VecEnv API
    def reset(self):
        seeds = list(self._seeds)
        obs, infos = self.venv.reset(seed=seeds, options=self._options[0] or None)
        self.reset_infos = [_row(infos, i) for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final = info.get("final_info", {})
            for i in np.flatnonzero(dones):
                end = _row(final, int(i))
                end["terminal_observation"] = info["final_obs"][i]
                end["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                end["failure"] = info["failure"][i]
                infos[i] = end
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
