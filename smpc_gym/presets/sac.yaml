# SAC hyperparameters in rl-zoo format (hyperparams/sac.yml): one key per env id plus default.
# Read by `smpc-gym train --algo sac` and by rl_zoo3 (`--conf-file agents/sac.yaml`).
default: &sac_default
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  n_envs: 1
  learning_rate: !!float 7.3e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.02
  train_freq: 8
  gradient_steps: 4
  ent_coef: 'auto'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
smpc_gym/StaticObstacle-v0:
  <<: *sac_default
smpc_gym/Crosswind-v0:
  <<: *sac_default
smpc_gym/CurvedRoad-v0:
  <<: *sac_default
smpc_gym/HighwayReplay-v0:
  <<: *sac_default
