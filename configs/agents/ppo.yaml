# PPO hyperparameters in RL Zoo's format, read by flexcapture train and by RL Zoo
# (see sac.yaml and agents/hyperparams.py).
# Residual PPO: zero-initialised mean head (initial policy = the computed-torque baseline) and a
# small initial std exp(log_std_init) of the residual's full scale; reward normalisation only
# (the env already scales the observations to order one).

FlexCapture-v0: &three_link_ppo
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  n_envs: 2
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), activation_fn=nn.Tanh, log_std_init=-2.0, ortho_init=False)"
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_steps: 1024
  batch_size: 128
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  callback:
    - agents.residual.ResidualStart:
        zero_init_actor: true
        log_std_init: -2.0

FlexCapturePaper-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_envs: 2
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), activation_fn=nn.Tanh, log_std_init=-2.0, ortho_init=False)"
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_steps: 4096
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.998
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  callback:
    - agents.residual.ResidualStart:
        zero_init_actor: true
        log_std_init: -2.0

# the tumbling target (issue 13): FlexCapture-v0's settings, the same three_link robot and period
FlexCaptureTumbling-v0: *three_link_ppo

# flexcapture train's evaluation and checkpoint schedule [environment steps]. RL Zoo does not
# read this section (its command line has --eval-freq, --eval-episodes and --save-freq).
flexcapture_train:
  FlexCapture-v0: &three_link_schedule
    eval_freq: 20000
    eval_episodes: 10
    checkpoint_freq: 20000
  FlexCapturePaper-v0:
    eval_freq: 50000
    eval_episodes: 10
    checkpoint_freq: 50000
  FlexCaptureTumbling-v0: *three_link_schedule
