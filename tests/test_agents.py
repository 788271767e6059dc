"""Smoke tests of ``flexcapture train / evaluate / compare`` and the residual-policy helpers.

Fast by construction: tiny networks, a few hundred environment steps, episodes capped at
``CAP`` steps (``--max-episode-steps``), 1-2 evaluation episodes. Everything runs in this process
through ``agents.cli.main`` (no subprocess start-up); the shipped hyperparameter files are used
with ``--params`` overrides, so they are exercised too.
"""
from __future__ import annotations

import json
import signal
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from agents import hyperparams as hp  # noqa: E402
from agents.callbacks import latest_checkpoint, list_checkpoints, vecnormalize_path  # noqa: E402
from agents.cli import main  # noqa: E402
from agents.evaluate import load_agent, mean_interval, wilson_interval  # noqa: E402
from agents.train import build_model, build_vec_env, check_env_id, set_torch_threads  # noqa: E402

ENV = "FlexCapture-v0"
CAP = 50  # steps per episode in these tests (a full episode is ~600)
TINY = {
    "sac": ["learning_starts:50", "buffer_size:2000", "batch_size:32", "policy_kwargs:dict(net_arch=[16, 16])"],
    "td3": ["learning_starts:50", "buffer_size:2000", "batch_size:32", "policy_kwargs:dict(net_arch=[16, 16])"],
    "ppo": ["n_steps:100", "batch_size:50", "n_epochs:2",
            "policy_kwargs:dict(net_arch=dict(pi=[16], vf=[16]), log_std_init=-2.0)"],
}
STEPS = {"sac": 300, "td3": 300, "ppo": 300}

set_torch_threads(1)


def train_args(algo: str, out: Path, steps: int | None = None, *extra: str, params: list[str] | None = None):
    args = ["train", "--algo", algo, "--env", ENV, "--hyperparams", f"configs/agents/{algo}.yaml",
            "--timesteps", str(steps or STEPS[algo]), "--seed", "0", "--out", str(out), "--n-envs", "1",
            "--eval-freq", "150", "--eval-episodes", "1", "--checkpoint-freq", "100",
            "--max-episode-steps", str(CAP), "--verbose", "0", "--no-progress-bar"]
    return args + ["--params", *TINY[algo], *(params or [])] + list(extra)


def read_run(out: Path) -> dict:
    return json.loads((out / "run.json").read_text())


def model_steps(path: Path) -> int:
    with zipfile.ZipFile(path) as z:
        return int(json.loads(z.read("data"))["num_timesteps"])


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    """A residual SAC run with VecNormalize and a short critic burn-in (the actor moves after 100
    updates), shared by the evaluate / compare / load tests."""
    out = tmp_path_factory.mktemp("runs") / "sac"
    params = ["normalize:true", "residual:{zero_init_actor: true, log_std_init: -2.0, actor_burn_in_steps: 100}"]
    assert main(train_args("sac", out, params=params)) == 0
    return out


# ------------------------------------------------------------------------------ train
def _check_run_dir(out: Path, algo: str, steps: int, normalize: bool) -> None:
    run = read_run(out)
    assert run["status"] == "finished" and run["num_timesteps"] == steps and run["algo"] == algo
    assert run["seed"] == 0 and run["versions"]["stable_baselines3"] and run["command"].startswith("flexcapture train")
    assert run["residual"]["applied"] is True
    for name in ("best_model.zip", "final_model.zip", "evaluations.npz"):
        assert (out / name).is_file(), name
    assert model_steps(out / "final_model.zip") == steps
    with np.load(out / "evaluations.npz") as ev:
        assert list(ev["timesteps"]) == [150, 300][: len(ev["timesteps"])] and len(ev["timesteps"]) == 2
    assert list((out / "tb").glob(f"{algo.upper()}_1/events.out.tfevents.*"))
    ckpt = latest_checkpoint(out / "checkpoints")
    assert ckpt is not None and ckpt.steps == steps
    assert (ckpt.replay_buffer is not None) == (algo in hp.OFF_POLICY)
    assert (ckpt.vecnormalize is not None) == normalize
    assert vecnormalize_path(out / "best_model.zip").is_file() == normalize
    assert len(list_checkpoints(out / "checkpoints")) == 2  # the older ones are pruned


def test_train_sac(sac_run):
    _check_run_dir(sac_run, "sac", STEPS["sac"], normalize=True)


@pytest.mark.parametrize("algo", ["td3", "ppo"])
def test_train_td3_ppo(algo, tmp_path):
    out = tmp_path / algo
    assert main(train_args(algo, out)) == 0
    # ppo.yaml normalises rewards (VecNormalize), td3.yaml does not
    _check_run_dir(out, algo, STEPS[algo], normalize=(algo == "ppo"))


def test_training_is_reproducible(tmp_path):
    """The same seed gives bit-identical weights (env seeds, action sampling, torch init)."""
    import torch
    from stable_baselines3 import SAC

    weights = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert main(train_args("sac", out, 200, "--eval-freq", "0",
                               params=["residual:{actor_burn_in_steps: 50}"])) == 0
        weights.append(SAC.load(out / "final_model.zip", device="cpu").policy.state_dict())
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    assert float(weights[0]["actor.mu.weight"].abs().max()) > 0  # the actor did learn after the burn-in


# ------------------------------------------------------------------------------ residual start
@pytest.mark.parametrize("algo", hp.ALGOS)
def test_residual_policy_starts_at_the_baseline(algo):
    """The zero-initialised actor's deterministic action is 0 (= the computed-torque baseline) on
    real observations, and so is the applied torque's deviation from the baseline."""
    raw = hp.load_hyperparams(hp.resolve_hyperparams_path(None, algo), ENV)
    spec = hp.build_spec(algo, raw, hp.parse_overrides(TINY[algo]))
    venv = build_vec_env(ENV, 1, 0, {}, CAP)
    try:
        model = build_model(spec, venv, seed=0, tensorboard_log=None, residual=True, verbose=0)
        obs = venv.reset()
        max_dev = 0.0
        for _ in range(20):
            action, _ = model.predict(obs, deterministic=True)
            assert np.max(np.abs(action)) < 1e-3
            obs, _, _, infos = venv.step(action)
            max_dev = max(max_dev, float(np.max(np.abs(infos[0]["tau_applied"] - infos[0]["tau_baseline"]))))
        assert max_dev < 1e-6
        if algo == "sac":  # small initial exploration: std = exp(log_std_init)
            _, log_std, _ = model.actor.get_action_dist_params(model.policy.obs_to_tensor(obs)[0])
            assert np.allclose(log_std.detach().numpy(), -2.0)
    finally:
        venv.close()


def test_actor_output_is_zero_detects_the_initial_policy():
    from agents.residual import actor_output_is_zero

    raw = hp.load_hyperparams(hp.resolve_hyperparams_path("configs/agents/sac.yaml", "sac"), ENV)
    spec = hp.build_spec("sac", raw, hp.parse_overrides(TINY["sac"]))
    venv = build_vec_env(ENV, 1, 0, {}, CAP)
    try:
        model = build_model(spec, venv, seed=0, tensorboard_log=None, residual=True, verbose=0)
        assert actor_output_is_zero(model)
        import torch

        with torch.no_grad():
            model.actor.mu.bias[0] = 1e-12  # any nonzero entry: not the baseline any more
        assert not actor_output_is_zero(model)
        assert not actor_output_is_zero(build_model(spec, venv, 0, None, residual=False, verbose=0))
    finally:
        venv.close()


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_residual_start_callback(algo):
    """agents.residual.ResidualStart (RL Zoo's callback entry) does what flexcapture train does:
    zeroes the actor at the start of learn, keeps SAC's actor still during the burn-in while the
    critic trains; a no-op outside residual mode; burn-in refused for PPO."""
    import torch
    from stable_baselines3 import PPO, SAC

    from agents.residual import ResidualStart, actor_output_is_zero

    cls = {"sac": SAC, "ppo": PPO}[algo]
    kw = {"sac": {"learning_starts": 20, "batch_size": 16, "buffer_size": 500},
          "ppo": {"n_steps": 40, "batch_size": 20, "n_epochs": 1}}[algo]
    for mode in ("residual", "torque"):
        venv = build_vec_env(ENV, 1, 0, {"action_mode": mode}, CAP)
        try:
            model = cls("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": [8]}, **kw)
            assert not actor_output_is_zero(model)
            burn_in = 1000 if algo == "sac" else 0
            critic_before = [p.clone()
                             for p in (model.critic if algo == "sac" else model.policy.value_net).parameters()]
            model.learn(40, callback=ResidualStart(log_std_init=-2.0, actor_burn_in_steps=burn_in))
            assert model._n_updates > 0
            critic_after = list((model.critic if algo == "sac" else model.policy.value_net).parameters())
            assert any(not torch.equal(a, b) for a, b in zip(critic_before, critic_after))
            if mode == "torque":
                assert not actor_output_is_zero(model)
            elif algo == "sac":
                assert actor_output_is_zero(model)  # still in the burn-in
                assert float(model.actor.log_std.bias.detach().mean()) == pytest.approx(-2.0)
            else:
                # log_std set by the start (SB3's own is 0); one PPO update then moved the zeroed mean head
                assert float(model.policy.log_std.detach().mean()) == pytest.approx(-2.0, abs=0.05)
                assert not actor_output_is_zero(model)
        finally:
            venv.close()
    if algo == "ppo":
        venv = build_vec_env(ENV, 1, 0, {}, CAP)
        try:
            model = PPO("MlpPolicy", venv, seed=0, device="cpu", **kw)
            with pytest.raises(ValueError, match="off-policy"):
                model.learn(40, callback=ResidualStart(actor_burn_in_steps=10))
        finally:
            venv.close()


def test_no_zero_init_outside_residual_mode():
    raw = hp.load_hyperparams(hp.resolve_hyperparams_path(None, "td3"), ENV)
    spec = hp.build_spec("td3", raw, hp.parse_overrides(TINY["td3"]))
    venv = build_vec_env(ENV, 1, 0, {"action_mode": "torque"}, CAP)
    try:
        model = build_model(spec, venv, seed=0, tensorboard_log=None, residual=False, verbose=0)
        action, _ = model.predict(venv.reset(), deterministic=True)
        assert np.max(np.abs(action)) > 1e-3
    finally:
        venv.close()


# ------------------------------------------------------------------------------ save / load
def test_save_load_round_trip(sac_run, tmp_path):
    """The saved best/final model + VecNormalize statistics give the same actions as the model in
    memory, and the actor has left zero after the burn-in."""
    from stable_baselines3 import SAC

    from agents.callbacks import save_model_files

    agent = load_agent(sac_run / "final_model.zip")
    assert agent.algo == "sac" and agent.normalizer is not None and agent.max_episode_steps == CAP
    obs = np.random.default_rng(0).normal(size=(32, 34)).astype(np.float32)
    a1 = agent.act(obs)
    assert np.max(np.abs(a1)) > 1e-4  # trained past the 100-update burn-in
    path = tmp_path / "copy.zip"
    agent.model.save(path)
    (tmp_path / "copy_vecnormalize.pkl").write_bytes(vecnormalize_path(sac_run / "final_model.zip").read_bytes())
    again = load_agent(path, algo="sac", env_id=ENV)
    np.testing.assert_array_equal(again.act(obs), a1)
    plain = SAC.load(path, device="cpu")
    np.testing.assert_array_equal(plain.predict(agent.normalizer.normalize_obs(obs), deterministic=True)[0], a1)
    # the atomic saver used by checkpoints writes the same model
    save_model_files(plain, tmp_path / "atomic.zip", save_replay_buffer=False)
    np.testing.assert_array_equal(SAC.load(tmp_path / "atomic.zip").predict(agent.normalizer.normalize_obs(obs),
                                                                           deterministic=True)[0], a1)


# ------------------------------------------------------------------------------ resume
def test_interrupt_and_resume_continue_the_step_count(tmp_path, monkeypatch):
    """SIGINT mid-run stops at a step, saves a checkpoint and exits 130; --resume continues from
    it with the replay buffer and finishes the total; extending a finished run also works."""
    from agents import callbacks

    out = tmp_path / "td3"
    handler_before = signal.getsignal(signal.SIGINT)
    original = callbacks.EpisodeMetricsCallback._on_step

    def interrupting(self):
        if self.num_timesteps == 170:
            signal.raise_signal(signal.SIGINT)
        return original(self)

    monkeypatch.setattr(callbacks.EpisodeMetricsCallback, "_on_step", interrupting)
    assert main(train_args("td3", out, 300)) == 130
    monkeypatch.setattr(callbacks.EpisodeMetricsCallback, "_on_step", original)
    run = read_run(out)
    assert run["status"] == "interrupted" and run["num_timesteps"] == 170
    ckpt = latest_checkpoint(out / "checkpoints")
    assert ckpt.steps == 170 and ckpt.replay_buffer is not None
    assert not (out / "final_model.zip").exists()
    assert signal.getsignal(signal.SIGINT) is handler_before  # handlers restored

    assert main(["train", "--resume", "--out", str(out), "--verbose", "0", "--no-progress-bar"]) == 0
    run = read_run(out)
    assert run["status"] == "finished" and run["num_timesteps"] == 300
    assert [(s["from_timesteps"], s["to_timesteps"]) for s in run["sessions"]] == [(0, 170), (170, 300)]
    assert model_steps(out / "final_model.zip") == 300
    from stable_baselines3.common.save_util import load_from_pkl

    buffer = load_from_pkl(latest_checkpoint(out / "checkpoints").replay_buffer)
    assert buffer.size() > 250  # the first session's transitions were restored (not just the last 130)
    assert len(list((out / "tb").iterdir())) == 1  # the same TensorBoard run continues
    with np.load(out / "evaluations.npz") as ev:  # evaluations continue, not overwritten
        assert list(ev["timesteps"]) == [150, 300]

    # a finished run: nothing to do, unless the total grows
    assert main(["train", "--resume", "--out", str(out), "--verbose", "0", "--no-progress-bar"]) == 0
    assert main(["train", "--resume", "--out", str(out), "--timesteps", "400", "--verbose", "0",
                 "--no-progress-bar"]) == 0
    assert read_run(out)["num_timesteps"] == 400 and model_steps(out / "final_model.zip") == 400


def test_ppo_resume_stops_at_the_total(tmp_path, monkeypatch, capsys):
    """A PPO run interrupted in the middle of a rollout resumes to exactly the total (SB3 alone
    finishes the rollout it is in: 170 + 2 x 100 = 370 of 300) and reports the time of both
    sessions; a run that ends on a rollout boundary still learns from its last rollout."""
    from stable_baselines3 import PPO

    from agents import callbacks

    out = tmp_path / "ppo"
    original = callbacks.EpisodeMetricsCallback._on_step

    def interrupting(self):
        if self.num_timesteps == 170:
            signal.raise_signal(signal.SIGINT)
        return original(self)

    monkeypatch.setattr(callbacks.EpisodeMetricsCallback, "_on_step", interrupting)
    assert main(train_args("ppo", out, 300, "--eval-freq", "0")) == 130
    monkeypatch.setattr(callbacks.EpisodeMetricsCallback, "_on_step", original)
    capsys.readouterr()
    assert main(["train", "--resume", "--out", str(out), "--verbose", "0", "--no-progress-bar"]) == 0
    printed = capsys.readouterr().out
    run = read_run(out)
    assert run["num_timesteps"] == 300 and model_steps(out / "final_model.zip") == 300
    assert [(s["from_timesteps"], s["to_timesteps"]) for s in run["sessions"]] == [(0, 170), (170, 300)]
    # rollouts of n_steps = 100 x 2 epochs: 0-100 learned, 100-170 cut; 170-270 learned, 270-300 cut
    assert PPO.load(out / "final_model.zip", device="cpu")._n_updates == 2 * 2
    walls = [s["wall_time_s"] for s in run["sessions"]]
    assert run["wall_time_s"] == pytest.approx(sum(walls), abs=2e-3) and min(walls) > 0
    assert f"finished 300 steps in {sum(walls):.1f} s over 2 sessions (this one: 130 steps in" in printed

    fresh = tmp_path / "ppo_fresh"  # 300 = 3 whole rollouts: all three are learned from
    assert main(train_args("ppo", fresh, 300, "--eval-freq", "0")) == 0
    assert PPO.load(fresh / "final_model.zip", device="cpu")._n_updates == 3 * 2


def test_incomplete_checkpoints_are_skipped(tmp_path):
    """A checkpoint without its manifest or with a missing file (killed while saving) is ignored."""
    d = tmp_path / "checkpoints"
    d.mkdir()
    for steps in (100, 200, 300):
        (d / f"model_{steps}_steps.zip").write_bytes(b"x")
        (d / f"model_{steps}_steps_replay_buffer.pkl").write_bytes(b"x")
        files = {"model": f"model_{steps}_steps.zip", "replay_buffer": f"model_{steps}_steps_replay_buffer.pkl"}
        if steps != 300:  # 300: killed before the manifest was written
            (d / f"model_{steps}_steps.json").write_text(json.dumps({"num_timesteps": steps, "files": files}))
    (d / "model_200_steps_replay_buffer.pkl").unlink()  # 200: a file is missing
    assert latest_checkpoint(d).steps == 100


# ------------------------------------------------------------------------------ evaluate / compare
def test_evaluate(sac_run, tmp_path, capsys):
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--model", str(sac_run / "best_model.zip"), "--episodes", "2", "--seed", "3",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "capture success rate" in printed and "95 % interval" in printed
    data = json.loads(out.read_text())
    assert data["episodes"] == 2 and [e["seed"] for e in data["per_episode"]] == [3, 4]
    summary = data["summary"]
    for key in ("success_rate", "peak_impact_force_N", "max_base_attitude_dev_rad", "base_position_drift_m",
                "tracking_rms_m", "residual_vibration_J", "control_effort_N2m2s", "episode_return"):
        assert key in summary
    assert summary["success_rate"]["method"] == "wilson" and summary["success_rate"]["n"] == 2
    assert summary["episode_return"]["n"] == 2 and summary["episode_return"]["low"] <= summary["episode_return"]["high"]
    assert all(e["episode_length"] == CAP for e in data["per_episode"])
    csv_rows = (tmp_path / "eval.csv").read_text().splitlines()
    assert csv_rows[0].startswith("controller,metric") and len(csv_rows) == 1 + 8
    assert len((tmp_path / "eval_episodes.csv").read_text().splitlines()) == 3
    # deterministic: the same seeds give the same episodes
    assert main(["evaluate", "--model", str(sac_run / "best_model.zip"), "--episodes", "2", "--seed", "3",
                 "--out", str(tmp_path / "again.json")]) == 0
    again = json.loads((tmp_path / "again.json").read_text())
    assert again["per_episode"] == data["per_episode"]


def test_compare(sac_run, tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--model", str(sac_run / "best_model.zip"), "--torque-model",
                 str(sac_run / "final_model.zip"), "--episodes", "2", "--seed", "1", "--out", str(out)]) == 0
    table = (out / "compare.md").read_text()
    assert table.strip() in capsys.readouterr().out
    lines = table.splitlines()
    assert lines[0].startswith("| metric | baseline | residual SAC |") and "vs baseline (paired)" in lines[0]
    assert any(line.startswith("| capture success rate") for line in lines)
    data = json.loads((out / "compare.json").read_text())
    assert data["same_episodes"] is True
    # best_model.zip is the initial (zero-residual) policy iff the evaluation at 150 steps picked
    # it: its 100 gradient updates are all in the actor burn-in; final_model.zip is past it
    with np.load(sac_run / "evaluations.npz") as ev:
        best_at = int(ev["timesteps"][np.argmax(ev["results"].mean(axis=1))])  # SB3 keeps the first best
    assert data["initial_policy"] == (["residual SAC"] if best_at == 150 else [])
    assert ("is the initial policy" in table) == (best_at == 150)
    names = list(data["summary"])
    assert names[0] == "baseline" and len(names) == 3
    base = data["per_episode"]["baseline"]
    assert [e["seed"] for e in base] == [1, 2] and all(e["action_rms"] == 0 for e in base)
    assert data["controllers"]["baseline"]["env_kwargs"]["action_mode"] == "residual"
    for name in ("compare_metrics.png", "compare_timeseries_seed1.png", "compare.csv", "compare_episodes.csv"):
        assert (out / name).stat().st_size > 0, name


def test_compare_zero_residual_equals_baseline(tmp_path, capsys):
    """A residual policy that has not moved (burn-in not over) flies exactly the baseline on the
    same seeded episodes: the comparison is paired episode by episode."""
    out = tmp_path / "sac0"
    assert main(train_args("sac", out, 120, "--eval-freq", "0")) == 0  # burn-in 5000 > 70 updates
    assert main(["compare", "--model", str(out / "final_model.zip"), "--episodes", "2", "--out",
                 str(tmp_path / "cmp"), "--no-plots"]) == 0
    data = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    base, policy = data["per_episode"]["baseline"], data["per_episode"]["residual SAC"]
    assert policy == base
    # and compare says why: the selected model is the initial (zero-residual) policy
    assert data["initial_policy"] == ["residual SAC"]
    assert "NOTE: residual SAC" in (tmp_path / "cmp" / "compare.md").read_text()
    assert "is the initial policy" in capsys.readouterr().out


# ------------------------------------------------------------------------------ CLI errors and help
@pytest.mark.parametrize("argv, message", [
    (["train", "--algo", "dqn", "--out", "{tmp}/x"], "unknown algo 'dqn'"),
    (["train", "--algo", "sac", "--env", "FlexCapture-v9", "--out", "{tmp}/x"], "unknown env id 'FlexCapture-v9'"),
    (["train", "--algo", "sac", "--env", "NoSuchEnv-v0", "--out", "{tmp}/x"], "unknown env id"),
    (["train", "--algo", "sac", "--hyperparams", "{tmp}/missing.yaml", "--out", "{tmp}/x"], "not found"),
    (["train", "--algo", "sac", "--params", "lerning_rate:0.1", "--out", "{tmp}/x"], "did you mean 'learning_rate'"),
    (["train", "--algo", "sac", "--params", "policy_kwargs:__import__('os')", "--out", "{tmp}/x"], "not allowed"),
    (["train", "--algo", "sac", "--env-kwargs", "actionmode:torque", "--timesteps", "10", "--out", "{tmp}/x"],
     "did you mean 'action_mode'"),
    # several envs in worker processes: the env kwargs are checked in this process, before they start
    (["train", "--algo", "ppo", "--n-envs", "2", "--vec-env", "subproc", "--env-kwargs", "residual_scal:0.1",
      "--timesteps", "10", "--out", "{tmp}/x"],
     "unknown keyword argument(s) 'residual_scal' (did you mean 'residual_scale'?)"),
    (["train", "--algo", "sac", "--max-episode-steps", "0", "--out", "{tmp}/x"],
     "--max-episode-steps must be >= 1, or -1 for no cap"),
    (["evaluate", "--model", "{tmp}/ppo.zip", "--algo", "sac", "--episodes", "1"],
     "holds a PPO model, not SAC: pass --algo ppo"),
    (["train", "--resume", "--out", "{tmp}/nothing"], "no run to resume"),
    (["train", "--out", "{tmp}/x"], "--algo is required"),
    (["evaluate", "--model", "{tmp}/missing.zip", "--episodes", "1"], "model file"),
    (["evaluate", "--model", "{tmp}/bad.zip", "--episodes", "1"], "not a Stable-Baselines3 model"),
    (["compare", "--model", "{tmp}/missing.zip"], "not found"),
    (["baseline", "--target-spin", "nan", "--out", "{tmp}/x"], "must be finite"),
])
def test_cli_errors_are_one_line(argv, message, tmp_path, capsys, ppo_pendulum):
    (tmp_path / "bad.zip").write_text("not a zip")
    (tmp_path / "ppo.zip").write_bytes(ppo_pendulum.read_bytes())
    assert main([a.replace("{tmp}", str(tmp_path)) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"flexcapture {argv[0]}: error:") and message in err
    assert not (tmp_path / "x").exists()  # a run that never started leaves no directory behind


@pytest.fixture(scope="module")
def ppo_pendulum(tmp_path_factory):
    """An untrained SB3 PPO model file (Pendulum: no FlexCapture env needed to build it)."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    path = tmp_path_factory.mktemp("ppo") / "ppo.zip"
    PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=64, batch_size=32, device="cpu").save(path)
    return path


def test_evaluate_loads_the_algo_the_file_holds(ppo_pendulum):
    from agents.evaluate import detect_algo

    assert detect_algo(ppo_pendulum) == "ppo"
    assert load_agent(ppo_pendulum, env_id=ENV).algo == "ppo"
    assert load_agent(ppo_pendulum, algo="PPO", env_id=ENV).algo == "ppo"


def test_max_episode_steps_minus_one_is_no_cap():
    """-1 (train/evaluate help, the env docstring, gymnasium): no TimeLimit; None: the registered one."""
    import gymnasium as gym

    from agents.cli import build_parser
    from agents.train import NO_EPISODE_CAP, make_env
    from flexcapture_env.envs.capture_env import FlexCaptureEnv

    def time_limit(env):
        while isinstance(env, gym.Wrapper):
            if isinstance(env, gym.wrappers.TimeLimit):
                return env._max_episode_steps
            env = env.env
        return None

    assert NO_EPISODE_CAP == -1 and "or -1 for none" in FlexCaptureEnv.__doc__
    assert time_limit(make_env(ENV, {}, NO_EPISODE_CAP)) is None
    assert time_limit(make_env(ENV, {}, 7)) == 7
    assert time_limit(make_env(ENV)) == gym.spec(ENV).max_episode_steps
    parser = build_parser()
    for command in ("train", "evaluate", "compare"):
        sub = parser._subparsers._group_actions[0].choices[command]
        (action,) = [a for a in sub._actions if a.dest == "max_episode_steps"]
        assert "-1 = no cap" in action.help, command


@pytest.mark.parametrize("command", ["train", "evaluate", "compare"])
def test_torch_threads_default_to_one(command):
    from agents.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices[command]
    (action,) = [a for a in sub._actions if a.dest == "threads"]
    assert action.default == 1


def test_train_refuses_to_overwrite_a_run(sac_run, capsys):
    assert main(["train", "--algo", "sac", "--out", str(sac_run)]) == 2
    assert "--resume" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["train", "evaluate", "compare"])
def test_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert f"usage: flexcapture {command}" in capsys.readouterr().out


# ------------------------------------------------------------------------------ units
def test_shipped_hyperparams_are_valid():
    assert set(hp.available_hyperparams()) >= set(hp.ALGOS)
    for algo in hp.ALGOS:
        path = hp.resolve_hyperparams_path(algo, algo)  # the packaged file, by name
        assert path.read_text() == hp.resolve_hyperparams_path(f"configs/agents/{algo}.yaml", algo).read_text()
        for env_id in ("FlexCapture-v0", "FlexCapturePaper-v0"):
            check_env_id(env_id)
            spec = hp.build_spec(algo, hp.load_hyperparams(path, env_id))
            assert spec.n_timesteps and spec.residual.zero_init_actor


def test_policy_kwargs_parsing():
    import torch.nn as nn

    kw = hp.parse_policy_kwargs("dict(net_arch=dict(pi=[64, 64], vf=[32]), activation_fn=nn.Tanh, log_std_init=-2)")
    assert kw == {"net_arch": {"pi": [64, 64], "vf": [32]}, "activation_fn": nn.Tanh, "log_std_init": -2}
    assert hp.parse_policy_kwargs({"activation_fn": "ReLU"})["activation_fn"] is nn.ReLU
    for bad in ("__import__('os').system('true')", "open('x')", "dict(a=lambda: 1)"):
        with pytest.raises(ValueError):
            hp.parse_policy_kwargs(bad)
    assert hp.parse_normalize("dict(norm_obs=False, norm_reward=True)", 0.99) == \
        {"norm_obs": False, "norm_reward": True, "gamma": 0.99}
    assert hp.parse_normalize(False) is None
    assert hp.build_spec("sac", {"learning_rate": "lin_1e-3"}).model_kwargs["learning_rate"](0.5) == 5e-4


def test_intervals():
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4902, abs=1e-4) and high == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(0, 5)[0] == 0.0
    s = mean_interval([1.0, 2.0, 3.0, 4.0, float("nan")])
    assert s["n"] == 4 and s["mean"] == 2.5
    assert s["low"] == pytest.approx(2.5 - 3.182446 * np.std([1, 2, 3, 4], ddof=1) / 2, rel=1e-5)
    b = mean_interval(list(np.arange(20.0)), "bootstrap", seed=1)
    assert b["low"] < 9.5 < b["high"] and b == mean_interval(list(np.arange(20.0)), "bootstrap", seed=1)
