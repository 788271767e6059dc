# SAC hyperparameters in RL Zoo's format: top-level key = env id, values = SB3 SAC kwargs plus
# the keys RL Zoo's loader consumes (n_timesteps, policy, policy_kwargs, normalize, n_envs,
# env_kwargs, callback) - see agents/hyperparams.py. Both `flexcapture train` and RL Zoo read it:
#   python -m rl_zoo3.train --algo sac --env FlexCapture-v0 --gym-packages flexcapture_env \
#       --conf-file configs/agents/sac.yaml
# The residual start is the callback agents.residual.ResidualStart; flexcapture train's
# evaluation / checkpoint schedule is the flexcapture_train section at the end.
#
# Residual SAC on top of the computed-torque baseline (action_mode "residual", the env default):
# the actor's output layer starts at zero (initial policy = the baseline) with a small exploration
# std exp(log_std_init) of the residual's full scale (0.2 x torque limit), SB3's uniform-random
# warm-up is kept short (learning_starts), and the critic trains alone for actor_burn_in_steps
# gradient steps before the actor moves (Silver et al. 2018; Johannink et al. 2019).
# The observations are already scaled to order one by the env (observation.SCALES), and rare
# entries (contact force, grasp flag) would be blown up by running statistics: no VecNormalize.
#
# Reward: the env's default weights (flexcapture_env.envs.rewards). Over a zero-residual
# three_link episode the impact_peak term sums to about -0.016 and base_attitude to about -0.1
# (against +10 for capture + success), so they barely shape the policy. The README's result
# aims the residual at impact force and base attitude through the command line (evaluate and
# compare then use the same weights for every controller, the run's env kwargs):
#   --params learning_rate:0.0001 gamma:0.98 --env-kwargs "residual_scale:0.05"
#   "reward_weights:{impact_peak: 250.0, base_attitude: 12.0, effort: 2.0}"
# (with FlexCapture-v0's registered observation_scales the attitude reference is 2 mrad; the
# baseline's episode then costs about -4 in impact_peak and -11 in base_attitude). A small
# residual (0.05 of the torque limit) with an effort weight keeps the policy near the baseline;
# with residual_scale 0.2, or an attitude weight of 3000 at the old 0.05 rad scale, training
# lost the captures.

FlexCapture-v0: &three_link_sac
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[256, 256])"
  normalize: false
  learning_rate: !!float 3e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.01
  callback:
    - agents.residual.ResidualStart:
        zero_init_actor: true
        log_std_init: -2.0
        actor_burn_in_steps: 5000

# 2 ms control period: ~5x more steps per episode than FlexCapture-v0, so a longer horizon.
FlexCapturePaper-v0:
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[256, 256])"
  normalize: false
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.998
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.01
  callback:
    - agents.residual.ResidualStart:
        zero_init_actor: true
        log_std_init: -2.0
        actor_burn_in_steps: 10000

# the tumbling target (issue 13): FlexCapture-v0's settings, the same three_link robot and period
FlexCaptureTumbling-v0: *three_link_sac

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
