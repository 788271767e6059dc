"""Training callbacks: crash-safe checkpoints, seeded evaluation, episode metrics, stop on a signal.

* :class:`CheckpointSaver`: every ``save_freq`` *environment steps* (``model.num_timesteps``, so
  the schedule is the same with any ``n_envs`` and after a resume) writes
  ``checkpoints/model_<N>_steps.zip`` + ``..._vecnormalize.pkl`` (when normalising) +
  ``..._replay_buffer.pkl`` (off-policy) and then ``model_<N>_steps.json``, the manifest. Each file
  is written to a temporary name and renamed, and the manifest comes last, so a run killed at any
  moment (even ``kill -9`` while saving) leaves the previous complete checkpoint intact:
  :func:`latest_checkpoint` only returns checkpoints whose manifest and files all exist.
* :class:`SeededEvalCallback`: SB3's ``EvalCallback`` on the same seeded episodes at every
  evaluation (so ``best_model.zip`` is picked on a fixed test set), continuing
  ``evaluations.npz`` after a resume instead of overwriting it; with :class:`SaveBestModel` as
  ``callback_on_new_best`` it writes ``best_model.zip`` + its VecNormalize statistics atomically.
* :class:`EpisodeMetricsCallback`: logs the env's end-of-episode metrics (success, peak impact
  force, base attitude, ...) of the training episodes to TensorBoard under ``episode/``.
* :class:`StopOnSignal` with :func:`graceful_signals`: SIGINT / SIGTERM stop the training at the
  next step boundary (so the caller can write a final checkpoint); a second signal aborts.
* :class:`StopAtTimesteps`: stop at the run's total number of environment steps (SB3 itself
  finishes the last PPO rollout, which overshoots a total that is not a whole number of rollouts
  from the start, e.g. after a resume from a checkpoint in the middle of a rollout).
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import signal
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

CHECKPOINT_PREFIX = "model"
_CKPT_RE = re.compile(rf"^{CHECKPOINT_PREFIX}_(\d+)_steps\.json$")
#: metrics the env puts in the last step's info (logged as episode/<name>)
EPISODE_METRICS = ("is_success", "peak_impact_force_N", "max_base_attitude_dev_rad", "base_position_drift_m",
                   "tracking_rms_m", "residual_vibration_J", "capture_time_s", "control_effort_N2m2s")


def vecnormalize_path(model_path: str | Path) -> Path:
    """The VecNormalize statistics that belong to a saved model: ``<stem>_vecnormalize.pkl``."""
    p = Path(model_path)
    stem = p.name[:-4] if p.name.endswith(".zip") else p.name
    return p.with_name(f"{stem}_vecnormalize.pkl")


def replay_buffer_path(model_path: str | Path) -> Path:
    p = Path(model_path)
    stem = p.name[:-4] if p.name.endswith(".zip") else p.name
    return p.with_name(f"{stem}_replay_buffer.pkl")


def _atomic_write(path: Path, write) -> None:
    """``write(file_object)`` into ``path`` via a temporary file and a rename."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_model_files(model, model_path: Path, save_replay_buffer: bool) -> dict[str, str]:
    """Model, VecNormalize (if any) and replay buffer (if asked) next to ``model_path``, atomically."""
    model_path = Path(model_path)
    model_path.parent.mkdir(parents=True, exist_ok=True)
    files = {"model": model_path.name}
    _atomic_write(model_path, model.save)
    venv = model.get_vec_normalize_env()
    if venv is not None:
        vn = vecnormalize_path(model_path)
        import pickle

        _atomic_write(vn, lambda f: pickle.dump(venv, f))
        files["vecnormalize"] = vn.name
    if save_replay_buffer and getattr(model, "replay_buffer", None) is not None:
        rb = replay_buffer_path(model_path)
        _atomic_write(rb, model.save_replay_buffer)
        files["replay_buffer"] = rb.name
    return files


@dataclass(frozen=True)
class Checkpoint:
    steps: int
    model: Path
    vecnormalize: Path | None
    replay_buffer: Path | None


def list_checkpoints(directory: str | Path) -> list[Checkpoint]:
    """Complete checkpoints in ``directory``, oldest first."""
    directory = Path(directory)
    out = []
    if not directory.is_dir():
        return out
    for entry in directory.iterdir():
        m = _CKPT_RE.match(entry.name)
        if not m:
            continue
        try:
            manifest = json.loads(entry.read_text())
        except (OSError, ValueError):
            continue
        files = {k: directory / v for k, v in manifest.get("files", {}).items()}
        if "model" not in files or not all(p.is_file() for p in files.values()):
            continue
        out.append(Checkpoint(int(manifest.get("num_timesteps", m.group(1))), files["model"],
                              files.get("vecnormalize"), files.get("replay_buffer")))
    return sorted(out, key=lambda c: c.steps)


def latest_checkpoint(directory: str | Path) -> Checkpoint | None:
    found = list_checkpoints(directory)
    return found[-1] if found else None


class CheckpointSaver(BaseCallback):
    """Crash-safe periodic checkpoints (module docstring); ``save()`` writes one now."""

    def __init__(self, save_dir: str | Path, save_freq: int, save_replay_buffer: bool, keep_last: int = 2,
                 verbose: int = 0):
        super().__init__(verbose)
        self.save_dir = Path(save_dir)
        self.save_freq = int(save_freq)
        self.save_replay_buffer = save_replay_buffer
        self.keep_last = max(1, int(keep_last))
        self._next = None

    def _init_callback(self) -> None:
        self.save_dir.mkdir(parents=True, exist_ok=True)

    def _on_training_start(self) -> None:
        n = self.model.num_timesteps
        self._next = (n // self.save_freq + 1) * self.save_freq if self.save_freq > 0 else None

    def _on_step(self) -> bool:
        if self._next is not None and self.num_timesteps >= self._next:
            self.save()
            self._next = (self.num_timesteps // self.save_freq + 1) * self.save_freq
        return True

    def save(self) -> Checkpoint:
        steps = int(self.model.num_timesteps)
        existing = latest_checkpoint(self.save_dir)
        if existing is not None and existing.steps == steps:
            return existing
        model_path = self.save_dir / f"{CHECKPOINT_PREFIX}_{steps}_steps.zip"
        files = save_model_files(self.model, model_path, self.save_replay_buffer)
        manifest = {"num_timesteps": steps, "files": files}
        _atomic_write(self.save_dir / f"{CHECKPOINT_PREFIX}_{steps}_steps.json",
                      lambda f: f.write((json.dumps(manifest, indent=2) + "\n").encode()))
        if self.verbose:
            print(f"checkpoint: {model_path} ({steps} steps)")
        self._prune()
        return latest_checkpoint(self.save_dir)

    def _prune(self) -> None:
        for old in list_checkpoints(self.save_dir)[:-self.keep_last]:
            manifest = self.save_dir / f"{CHECKPOINT_PREFIX}_{old.steps}_steps.json"
            with contextlib.suppress(OSError):
                manifest.unlink()  # first, so a half-deleted checkpoint is never "complete"
            for p in (old.model, old.vecnormalize, old.replay_buffer):
                if p is not None:
                    with contextlib.suppress(OSError):
                        p.unlink()


class SeededEvalCallback(EvalCallback):
    """``EvalCallback`` on the same seeded episodes every time (module docstring).

    :param eval_seed: seed of the eval env at the start of every evaluation.
    :param eval_freq_steps: evaluate every this many environment steps (``num_timesteps``).
    """

    def __init__(self, eval_env, eval_seed: int, eval_freq_steps: int, **kwargs):
        super().__init__(eval_env, eval_freq=1, **kwargs)
        self.eval_seed = int(eval_seed)
        self.eval_freq_steps = int(eval_freq_steps)
        self._next = None

    def _init_callback(self) -> None:
        super()._init_callback()
        if self.log_path is not None and os.path.isfile(self.log_path + ".npz"):
            with np.load(self.log_path + ".npz") as data:  # continue after a resume
                keep = data["timesteps"] <= self.model.num_timesteps
                self.evaluations_timesteps = [int(t) for t in data["timesteps"][keep]]
                self.evaluations_results = [list(r) for r in data["results"][keep]]
                self.evaluations_length = [list(r) for r in data["ep_lengths"][keep]]
                if "successes" in data:
                    self.evaluations_successes = [list(r) for r in data["successes"][keep]]
            if self.evaluations_results:
                self.best_mean_reward = float(max(np.mean(r) for r in self.evaluations_results))

    def _on_training_start(self) -> None:
        n = self.model.num_timesteps
        self._next = (n // self.eval_freq_steps + 1) * self.eval_freq_steps if self.eval_freq_steps > 0 else None

    def _on_step(self) -> bool:
        if self._next is None or self.num_timesteps < self._next:
            return True
        self._next = (self.num_timesteps // self.eval_freq_steps + 1) * self.eval_freq_steps
        self.eval_env.seed(self.eval_seed)
        return super()._on_step()  # eval_freq = 1: evaluates now


class SaveBestModel(BaseCallback):
    """``callback_on_new_best`` of the eval callback: ``best_model.zip`` and its VecNormalize
    statistics (``best_model_vecnormalize.pkl``), written atomically (SB3's own best-model save is
    not, and has no statistics)."""

    def __init__(self, path: str | Path):
        super().__init__()
        self.path = Path(path)

    def _on_step(self) -> bool:
        save_model_files(self.model, self.path, save_replay_buffer=False)
        return True


class EpisodeMetricsCallback(BaseCallback):
    """Log the env's end-of-episode metrics of the training episodes (``episode/<metric>``)."""

    def _on_step(self) -> bool:
        infos, dones = self.locals.get("infos"), self.locals.get("dones")
        if infos is None or dones is None:
            return True
        for info, done in zip(infos, dones):
            if not done:
                continue
            for key in EPISODE_METRICS:
                value = info.get(key)
                if value is None:
                    continue
                value = float(value)
                if np.isfinite(value):
                    self.logger.record_mean(f"episode/{key}", value)
            failure = info.get("failure")
            if "is_success" in info:
                self.logger.record_mean("episode/failed", float(failure not in (None, "time_limit")))
        return True


class StopOnSignal(BaseCallback):
    """Stop training (return False) once ``flag["signal"]`` is set by :func:`graceful_signals`."""

    def __init__(self, flag: dict):
        super().__init__()
        self.flag = flag

    def _on_step(self) -> bool:
        return self.flag.get("signal") is None


class StopAtTimesteps(BaseCallback):
    """Stop an on-policy (PPO) run once ``model.num_timesteps`` reaches ``total`` (environment steps).

    SB3 finishes the rollout it is in (``n_steps`` x ``n_envs`` steps), so a total that is not a
    whole number of rollouts from the start overshoots, by up to a rollout (e.g. after resuming
    from a checkpoint written in the middle of a rollout). This stops at the step that reaches
    ``total`` (the first multiple of ``n_envs`` steps from the start that is >= ``total``); the
    partial rollout is then not learned from; at the last step of a full rollout it lets SB3 train.
    Off-policy runs (one step of all envs per collection) already end there: nothing to do.
    """

    def __init__(self, total: int):
        super().__init__()
        self.total = int(total)

    def _on_step(self) -> bool:
        from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

        if self.num_timesteps < self.total or not isinstance(self.model, OnPolicyAlgorithm):
            return True
        # locals of OnPolicyAlgorithm.collect_rollouts: n_steps = steps done before this one
        return self.locals["n_steps"] + 1 >= self.locals["n_rollout_steps"]  # False stops here


@contextlib.contextmanager
def graceful_signals(flag: dict, signals=(signal.SIGINT, signal.SIGTERM)):
    """While active, the first SIGINT/SIGTERM sets ``flag["signal"]``; a second one aborts."""
    previous = {}

    def handler(signum, frame):
        if flag.get("signal") is not None:  # second signal: give up at once
            for s, h in previous.items():
                signal.signal(s, h)
            raise KeyboardInterrupt
        flag["signal"] = signum
        print(f"\n{signal.Signals(signum).name} received: stopping at the next step and saving a checkpoint "
              f"(send it again to abort without saving)", flush=True)

    for s in signals:
        previous[s] = signal.signal(s, handler)
    try:
        yield flag
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
