# PPO hyperparameters in rl-zoo format (hyperparams/ppo.yml): one key per env id plus default.
# Read by `smpc-gym train --algo ppo` and by rl_zoo3 (`--conf-file agents/ppo.yaml`).
default: &ppo_default
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_envs: 8
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  max_grad_norm: 0.5
  normalize: "dict(norm_obs=True, norm_reward=False)"
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
smpc_gym/StaticObstacle-v0:
  <<: *ppo_default
smpc_gym/Crosswind-v0:
  <<: *ppo_default
smpc_gym/CurvedRoad-v0:
  <<: *ppo_default
smpc_gym/HighwayReplay-v0:
  <<: *ppo_default
