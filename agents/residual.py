"""Residual policy learning helpers: start the learned residual at zero, let the critic learn first.

In ``action_mode="residual"`` the env applies tau = clip(tau_baseline + residual_scale * L * a),
so a = 0 is the computed-torque baseline. Residual policy learning (Silver et al. 2018,
"Residual Policy Learning", arXiv 1812.06298; Johannink et al. 2019, "Residual Reinforcement
Learning for Robot Control", arXiv 1812.03201) starts the residual at zero, so the initial policy
*is* the baseline, and trains the critic alone for a while (a "burn-in") so the first actor
updates follow a value function that has already seen the baseline's behaviour:

* :func:`zero_init_actor` zeroes the actor's output layer (weights and bias): the deterministic
  action is exactly 0 for every observation (SAC: tanh(0); TD3: tanh(0); PPO: the Gaussian
  mean). The layers before it still learn: the output layer's weights get gradients from the
  first update on. For the stochastic policies it also sets the initial exploration std: SAC's
  state-dependent log-std head is zeroed with bias ``log_std_init``, PPO's log-std parameter is
  set to ``log_std_init``; exp(-2) = 0.14 of the residual's full scale.
* :class:`ActorBurnInCallback` skips the actor's (and SAC's entropy coefficient's) optimizer
  steps for the first ``n`` gradient updates (``model._n_updates``, saved with the model, so a
  resumed run does not burn in again); the critic trains from the start. Off-policy only.

SB3 still acts uniformly at random for ``learning_starts`` steps; keep that small for a residual
(uniform residuals of up to ``residual_scale`` of the torque limit are exploration around the
baseline the critic also needs to see) and put the rest of the warm-up into the burn-in.
"""
from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

#: the default initial log-std of the residual (std exp(-2) = 0.135 of its full scale)
DEFAULT_LOG_STD_INIT = -2.0
RESIDUAL_ENTRY_POINT = "flexcapture_env.envs.capture_env:FlexCaptureEnv"


def is_residual_env(env_id: str, env_kwargs: dict | None = None) -> bool:
    """True when ``env_id`` is a FlexCapture env in ``action_mode="residual"`` (its default)."""
    import gymnasium as gym

    try:
        spec = gym.spec(env_id.split(":", 1)[1] if ":" in env_id else env_id)
    except gym.error.Error:
        return False
    entry = spec.entry_point if isinstance(spec.entry_point, str) else \
        f"{spec.entry_point.__module__}:{spec.entry_point.__qualname__}"
    if entry != RESIDUAL_ENTRY_POINT:
        return False
    kwargs = {**(spec.kwargs or {}), **(env_kwargs or {})}
    return kwargs.get("action_mode", "residual") == "residual"


def _last_linear(module: th.nn.Module) -> th.nn.Linear:
    linears = [m for m in module.modules() if isinstance(m, th.nn.Linear)]
    if not linears:
        raise ValueError(f"no linear output layer in {type(module).__name__}")
    return linears[-1]


@th.no_grad()
def zero_init_actor(model, log_std_init: float | None = DEFAULT_LOG_STD_INIT) -> None:
    """Zero the actor's output layer of an SB3 SAC / TD3 / PPO model (in place, before training)."""
    from stable_baselines3 import PPO, SAC, TD3

    if isinstance(model, SAC):
        actor = model.actor
        out = _last_linear(actor.mu)
        out.weight.zero_()
        out.bias.zero_()
        if log_std_init is not None:
            if isinstance(actor.log_std, th.nn.Linear):  # state-dependent log std head
                actor.log_std.weight.zero_()
                actor.log_std.bias.fill_(log_std_init)
            else:  # gSDE: a parameter
                actor.log_std.fill_(log_std_init)
    elif isinstance(model, TD3):
        out = _last_linear(model.actor.mu)
        out.weight.zero_()
        out.bias.zero_()
        model.actor_target.load_state_dict(model.actor.state_dict())
    elif isinstance(model, PPO):
        policy = model.policy
        out = _last_linear(policy.action_net)
        out.weight.zero_()
        out.bias.zero_()
        if log_std_init is not None and isinstance(getattr(policy, "log_std", None), th.nn.Parameter):
            policy.log_std.fill_(log_std_init)
    else:
        raise ValueError(f"zero_init_actor: unsupported model {type(model).__name__}")


def max_abs_deterministic_action(model, observations: np.ndarray) -> float:
    """max |a| of the model's deterministic actions on a batch of (already normalised) observations."""
    actions, _ = model.predict(np.asarray(observations, dtype=np.float32), deterministic=True)
    return float(np.max(np.abs(actions)))


class ActorBurnInCallback(BaseCallback):
    """Skip the actor's optimizer steps (and SAC's entropy coefficient's) until the model has made
    ``n_updates`` gradient updates: the critic learns first (module docstring)."""

    def __init__(self, n_updates: int, verbose: int = 0):
        super().__init__(verbose)
        self.n_updates = int(n_updates)
        self._originals: list[tuple[th.optim.Optimizer, object]] = []
        self._announced = False

    def _frozen(self) -> bool:
        return self.model._n_updates < self.n_updates

    def _on_training_start(self) -> None:
        if self.n_updates <= 0 or not self._frozen():
            return
        optimizers = [self.model.actor.optimizer]
        ent = getattr(self.model, "ent_coef_optimizer", None)
        if ent is not None:
            optimizers.append(ent)
        for opt in optimizers:
            original = opt.step

            def step(*args, _original=original, **kwargs):
                if self._frozen():
                    return None
                if not self._announced and self.verbose:
                    print(f"actor burn-in over after {self.model._n_updates} critic updates")
                self._announced = True
                return _original(*args, **kwargs)

            opt.step = step
            self._originals.append((opt, original))

    def _on_step(self) -> bool:
        if self.n_updates > 0:
            self.logger.record("train/actor_frozen", float(self._frozen()))
        return True

    def _on_training_end(self) -> None:
        for opt, _ in self._originals:
            if "step" in vars(opt):
                del opt.step
        self._originals.clear()
