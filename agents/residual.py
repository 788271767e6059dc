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

:class:`ResidualStart` is both as one SB3 callback, for RL Zoo (``callback:`` entry of the
shipped ``configs/agents/*.yaml``, which RL Zoo builds by its dotted path); ``flexcapture train``
reads the same entry and applies it itself (:func:`apply_residual_start` at model creation and
:class:`ActorBurnInCallback`). :func:`actor_output_is_zero` tells whether a model's actor still
is the zero residual (``flexcapture compare`` says so).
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


def residual_log_std_init(model, settings) -> float | None:
    """The initial log-std the residual start sets: ``settings.log_std_init``, or for SAC (whose
    own initial std is ~1, the residual's full scale) ``DEFAULT_LOG_STD_INIT``."""
    from stable_baselines3 import SAC

    if settings.log_std_init is None and isinstance(model, SAC):
        return DEFAULT_LOG_STD_INIT
    return settings.log_std_init


def apply_residual_start(model, settings) -> None:
    """Zero the actor's output (with the initial log-std) if ``settings.zero_init_actor``."""
    if settings.zero_init_actor:
        zero_init_actor(model, log_std_init=residual_log_std_init(model, settings))


def _actor_output_layer(model) -> th.nn.Linear:
    from stable_baselines3 import PPO, SAC, TD3

    if isinstance(model, (SAC, TD3)):
        return _last_linear(model.actor.mu)
    if isinstance(model, PPO):
        return _last_linear(model.policy.action_net)
    raise ValueError(f"unsupported model {type(model).__name__} (sac, td3 or ppo)")


def actor_output_is_zero(model) -> bool:
    """True when the actor's output layer (weights and bias) is exactly zero: its deterministic
    action is then exactly 0 for every observation - in residual mode, the baseline itself (a
    zero-initialised actor before its first optimizer step, e.g. during the burn-in or an
    evaluation before the first update)."""
    out = _actor_output_layer(model)
    return bool(th.count_nonzero(out.weight) == 0 and th.count_nonzero(out.bias) == 0)


def venv_is_residual(venv) -> bool:
    """True when the first env of the VecEnv ``venv`` is a FlexCapture env in residual mode."""
    try:
        options = venv.get_attr("options", [0])[0]
    except AttributeError:
        return False
    return getattr(options, "action_mode", None) == "residual"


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


class ResidualStart(BaseCallback):
    """The residual start as one callback (for RL Zoo's ``callback:`` entries; module docstring).

    At the start of ``learn`` of a model that has made no gradient update yet (so never on a
    trained or resumed model), in a FlexCapture env in residual mode: zero the actor's output
    layer (:func:`apply_residual_start`); then, off-policy only, the critic trains alone for
    ``actor_burn_in_steps`` gradient updates (:class:`ActorBurnInCallback`). In any other env it
    does nothing (as ``flexcapture train``, which applies the residual start in residual mode only).

    :param zero_init_actor: start the residual at a = 0 (the computed-torque baseline).
    :param log_std_init: initial log-std of the residual's exploration (SAC default -2, PPO:
        none, its ``policy_kwargs.log_std_init`` stays).
    :param actor_burn_in_steps: gradient updates of the critic alone before the actor moves.
    """

    def __init__(self, zero_init_actor: bool = True, log_std_init: float | None = None,
                 actor_burn_in_steps: int = 0, verbose: int = 0):
        super().__init__(verbose)
        from agents.hyperparams import RESIDUAL_CALLBACK, ResidualSettings

        self.settings = ResidualSettings.parse({"zero_init_actor": zero_init_actor, "log_std_init": log_std_init,
                                                "actor_burn_in_steps": actor_burn_in_steps},
                                               where=RESIDUAL_CALLBACK)
        self.burn_in: ActorBurnInCallback | None = None
        self.applied = False

    def _init_callback(self) -> None:
        from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

        if not venv_is_residual(self.training_env):
            if self.verbose:
                print("ResidualStart: the env is not a FlexCapture env in residual mode; nothing to do")
            return
        n_burn_in = self.settings.actor_burn_in_steps
        if n_burn_in and not isinstance(self.model, OffPolicyAlgorithm):
            raise ValueError(f"actor_burn_in_steps is for the off-policy algorithms (sac, td3), not "
                             f"{type(self.model).__name__}")
        if self.model._n_updates == 0 and not self.applied:
            apply_residual_start(self.model, self.settings)
            self.applied = True
            if self.verbose:
                print("ResidualStart: actor output zeroed (initial policy = the computed-torque baseline)")
        if n_burn_in:
            self.burn_in = ActorBurnInCallback(n_burn_in, verbose=self.verbose)
            self.burn_in.init_callback(self.model)

    def _on_training_start(self) -> None:
        if self.burn_in is not None:
            self.burn_in.on_training_start(self.locals, self.globals)

    def _on_step(self) -> bool:
        return self.burn_in.on_step() if self.burn_in is not None else True

    def _on_training_end(self) -> None:
        if self.burn_in is not None:
            self.burn_in.on_training_end()
