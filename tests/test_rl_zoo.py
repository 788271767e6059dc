"""RL Zoo reads the shipped hyperparameter files as they are (configs/agents/*.yaml).

The fast tests check the files against RL Zoo's loader rules without RL Zoo: after the keys its
``ExperimentManager`` consumes itself, only SB3 constructor kwargs are left, and the residual
start is a ``callback`` entry RL Zoo can build by its dotted path. The slow ones run
``python -m rl_zoo3.train`` for a few hundred steps with the files (optional extra ``zoo``).
"""
from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from agents import hyperparams as hp  # no SB3 import at module level

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parent.parent
FILES = {algo: ROOT / "configs" / "agents" / f"{algo}.yaml" for algo in hp.ALGOS}
#: keys RL Zoo's ExperimentManager takes out before calling the SB3 constructor (rl_zoo3 2.3+,
#: exp_manager._preprocess_hyperparams / _preprocess_action_noise)
ZOO_KEYS = {"n_timesteps", "n_envs", "normalize", "env_kwargs", "frame_stack", "env_wrapper", "vec_env_wrapper",
            "callback", "monitor_kwargs", "noise_type", "noise_std"}
RL_ZOO = importlib.util.find_spec("rl_zoo3") is not None


def _env_sections(path: Path) -> dict:
    data = yaml.safe_load(path.read_text())
    return {k: v for k, v in data.items() if k != hp.RUN_SECTION}


@pytest.mark.parametrize("algo", hp.ALGOS)
def test_files_have_only_keys_rl_zoo_accepts(algo):
    cls = hp.algo_class(algo)
    valid = set(inspect.signature(cls.__init__).parameters) - {"self", "env"}
    for env_id, section in _env_sections(FILES[algo]).items():
        left = set(section) - ZOO_KEYS
        assert left <= valid, f"{algo}.yaml {env_id}: RL Zoo would pass {sorted(left - valid)} to {cls.__name__}"
        entries = hp.parse_callbacks(section.get("callback"))
        assert [name for name, _ in entries] == [hp.RESIDUAL_CALLBACK]
        module, _, name = hp.RESIDUAL_CALLBACK.rpartition(".")
        cls_cb = getattr(importlib.import_module(module), name)
        cls_cb(**entries[0][1])  # RL Zoo builds it like this


@pytest.mark.parametrize("algo, env_id, residual, schedule", [
    ("sac", "FlexCapture-v0", (True, -2.0, 5000), (10000, 10, 10000)),
    ("sac", "FlexCapturePaper-v0", (True, -2.0, 10000), (25000, 10, 25000)),
    ("td3", "FlexCapture-v0", (True, None, 5000), (10000, 10, 10000)),
    ("ppo", "FlexCapture-v0", (True, -2.0, 0), (20000, 10, 20000)),
    ("ppo", "FlexCapturePaper-v0", (True, -2.0, 0), (50000, 10, 50000)),
])
def test_flexcapture_train_reads_the_same_settings(algo, env_id, residual, schedule):
    """The residual start and the eval/checkpoint schedule moved to RL Zoo's places, with the values
    the files had before (residual: and eval_freq ... in the env's section)."""
    spec = hp.build_spec(algo, hp.load_hyperparams(FILES[algo], env_id))
    r = spec.residual
    assert (r.zero_init_actor, r.log_std_init, r.actor_burn_in_steps) == residual
    assert (spec.eval_freq, spec.eval_episodes, spec.checkpoint_freq) == schedule
    assert spec.callbacks == [] and "callback" not in spec.model_kwargs


def test_legacy_residual_key_and_overrides():
    legacy = hp.build_spec("sac", {"residual": {"actor_burn_in_steps": 7}})
    assert legacy.residual.actor_burn_in_steps == 7
    zoo = {"callback": [{hp.RESIDUAL_CALLBACK: {"actor_burn_in_steps": 9}}]}
    assert hp.build_spec("sac", zoo).residual.actor_burn_in_steps == 9
    # --params residual:{...} replaces the file's callback settings
    over = hp.build_spec("sac", zoo, {"residual": {"actor_burn_in_steps": 3}})
    assert over.residual.actor_burn_in_steps == 3
    with pytest.raises(ValueError, match="set twice"):
        hp.build_spec("sac", {**zoo, "residual": {"actor_burn_in_steps": 1}})
    with pytest.raises(ValueError, match=r"unknown key\(s\) 'actor_burn_in' \(did you mean 'actor_burn_in_steps'\?\)"):
        hp.build_spec("sac", {"callback": [{hp.RESIDUAL_CALLBACK: {"actor_burn_in": 1}}]})
    other = hp.build_spec("sac", {"callback": ["stable_baselines3.common.callbacks.StopTrainingOnMaxEpisodes"]})
    assert other.callbacks == [("stable_baselines3.common.callbacks.StopTrainingOnMaxEpisodes", {})]


def test_schedule_section_is_checked(tmp_path):
    path = tmp_path / "h.yaml"
    path.write_text("FlexCapture-v0:\n  eval_freq: 5\nflexcapture_train:\n  FlexCapture-v0:\n    eval_freq: 7\n")
    with pytest.raises(ValueError, match="set both"):
        hp.load_hyperparams(path, "FlexCapture-v0")
    path.write_text("FlexCapture-v0: {}\nflexcapture_train:\n  FlexCapture-v0:\n    eval_frq: 7\n")
    with pytest.raises(ValueError, match="did you mean 'eval_freq'"):
        hp.load_hyperparams(path, "FlexCapture-v0")
    with pytest.raises(ValueError, match="no hyperparameters for env 'flexcapture_train'"):
        hp.load_hyperparams(path, "flexcapture_train")


# ------------------------------------------------------------------------------ RL Zoo itself
#: RL Zoo overrides (-params) that keep a run to a few hundred steps and small networks; PPO's
#: learning rate 0 keeps the weights where ResidualStart put them, so the saved model shows it
ZOO_PARAMS = {
    "sac": ["learning_starts:50", "batch_size:32", "buffer_size:2000", "policy_kwargs:dict(net_arch=[16, 16])"],
    "ppo": ["n_envs:1", "n_steps:100", "batch_size:50", "n_epochs:1", "learning_rate:0.0",
            "policy_kwargs:dict(net_arch=dict(pi=[16], vf=[16]), log_std_init=-2.0, ortho_init=False)"],
}
ZOO_STEPS = 300


@pytest.mark.slow
@pytest.mark.skipif(not RL_ZOO, reason="rl_zoo3 is not installed (pip install -e '.[zoo]')")
@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_rl_zoo_trains_with_the_shipped_file(algo, tmp_path):
    """``python -m rl_zoo3.train --conf-file configs/agents/<algo>.yaml`` runs, and RL Zoo built
    ResidualStart from the file: the saved actor is still the zero residual (SAC: the critic
    trains, the actor burn-in of 5000 updates is not over; PPO: learning rate 0)."""
    from stable_baselines3 import PPO, SAC

    from agents.residual import actor_output_is_zero

    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", "FlexCapture-v0", "--gym-packages",
           "flexcapture_env", "--conf-file", str(FILES[algo]), "-n", str(ZOO_STEPS), "--eval-freq", "-1",
           "--num-threads", "1", "--seed", "0", "--device", "cpu", "--log-folder", str(tmp_path),
           "-params", *ZOO_PARAMS[algo]]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(cmd, check=False, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    saved = tmp_path / algo / "FlexCapture-v0_1" / "FlexCapture-v0.zip"
    model = {"sac": SAC, "ppo": PPO}[algo].load(saved, device="cpu")
    assert model.num_timesteps == ZOO_STEPS and model._n_updates > 0
    assert actor_output_is_zero(model)
    if algo == "sac":
        assert float(model.actor.log_std.bias.detach().mean()) == pytest.approx(-2.0)
