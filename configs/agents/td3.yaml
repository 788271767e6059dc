# TD3 hyperparameters in RL Zoo's format, read by flexcapture train and by RL Zoo
# (see sac.yaml and agents/hyperparams.py).
# Residual TD3: zero-initialised actor output (initial policy = the computed-torque baseline),
# Gaussian exploration noise of 0.1 of the residual's full scale, the critic trains alone for
# actor_burn_in_steps gradient steps before the actor moves.

FlexCapture-v0: &three_link_td3
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[256, 256])"
  normalize: false
  learning_rate: !!float 1e-3
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_delay: 2
  target_policy_noise: 0.1
  target_noise_clip: 0.3
  noise_type: normal
  noise_std: 0.1
  callback:
    - agents.residual.ResidualStart:
        zero_init_actor: true
        actor_burn_in_steps: 5000

FlexCapturePaper-v0:
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[256, 256])"
  normalize: false
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.998
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_delay: 2
  target_policy_noise: 0.1
  target_noise_clip: 0.3
  noise_type: normal
  noise_std: 0.1
  callback:
    - agents.residual.ResidualStart:
        zero_init_actor: true
        actor_burn_in_steps: 10000

# the tumbling target (issue 13): FlexCapture-v0's settings, the same three_link robot and period
FlexCaptureTumbling-v0: *three_link_td3

# flexcapture train's evaluation and checkpoint schedule [environment steps]. RL Zoo does not
# read this section (its command line has --eval-freq, --eval-episodes and --save-freq).
flexcapture_train:
  FlexCapture-v0: &three_link_schedule
    eval_freq: 10000
    eval_episodes: 10
    checkpoint_freq: 10000
  FlexCapturePaper-v0:
    eval_freq: 25000
    eval_episodes: 10
    checkpoint_freq: 25000
  FlexCaptureTumbling-v0: *three_link_schedule
