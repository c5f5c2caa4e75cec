# SAC hyperparameters in rl-zoo format (hyperparams/sac.yml): one key per env id plus default.
# Read by `smpc-gym train --algo sac` and by rl_zoo3 (`--conf-file agents/sac.yaml`).
# Replay ratio chosen by measured throughput on 2 cores (1 torch thread; python
# benchmarks/bench_rl.py): one gradient step costs about 10 ms here, so SAC's usual ratio of 1
# gives 88 env steps/s. n_envs 4 x train_freq 4 with 2 gradient steps (1 per 8 transitions)
# gives 631. The rest from `smpc-gym tune --algo sac --env Crosswind --trials 7 --timesteps
# 60000` (Optuna TPE + median pruner, 7 trials of 60k env steps on Crosswind-v0, validation
# seeds 20000-20009; docs/rl/tuning/sac_Crosswind.md): best trial 1 at 5.1 against -81 to 3.6
# for the other complete ones (3 were pruned), a weak signal: every trial was still near the
# start of its curve. It chose gSDE with an entropy target of -4.
# The action is the input *rate* (env_wrapper, smpc_gym/envs/wrappers.py): on the env's
# absolute commands, which the actuator rate-limits, the return is flat in the action outside
# one step's rate, SAC's actor gets no gradient there and learnt bang-bang steering (42-70 on
# Crosswind after 300k, 3 seeds: docs/rl/Crosswind_sac_command); on rates the same 3 seeds
# end at 248-302 over the last 20% of 300k, and at 266-344 when continued to 600k with
# `--timesteps 600000 --extend` (the shipped checkpoints; docs/rl/Crosswind).
default: &sac_default
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_envs: 4
  learning_rate: !!float 2.33e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.005
  train_freq: 4
  gradient_steps: 2
  ent_coef: 'auto'
  target_entropy: -4.0
  use_sde: true
  env_wrapper: smpc_gym.envs.wrappers.InputRateAction
  normalize: "dict(norm_obs=True, norm_reward=False)"
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"
smpc_gym/StaticObstacle-v0:
  <<: *sac_default
smpc_gym/Crosswind-v0:
  <<: *sac_default
smpc_gym/CurvedRoad-v0:
  <<: *sac_default
smpc_gym/HighwayReplay-v0:
  <<: *sac_default
