# PPO hyperparameters in rl-zoo format (hyperparams/ppo.yml): one key per env id plus default.
# Read by `smpc-gym train --algo ppo` and by rl_zoo3 (`--conf-file agents/ppo.yaml`).
# Tuned by `smpc-gym tune --algo ppo --env Crosswind --trials 10 --timesteps 120000` (Optuna
# TPE + median pruner on Crosswind-v0, objective: mean return of the last 3 evaluations on
# validation seeds 20000-20009; every trial: docs/rl/tuning/ppo_Crosswind.md). Search space:
# smpc_gym/agents/tuning.py.
default: &ppo_default
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 8
  n_steps: 256
  batch_size: 512
  n_epochs: 20
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.3
  ent_coef: !!float 4.9e-5
  learning_rate: !!float 1.78e-4
  max_grad_norm: 0.5
  normalize: "dict(norm_obs=True, norm_reward=False)"
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
smpc_gym/StaticObstacle-v0:
  <<: *ppo_default
# Crosswind: the learning rate decays linearly to zero (rl-zoo's lin_<rate>); at the constant
# rate the curves oscillate instead of settling (docs/rl/README.md; the runs:
# docs/rl/Crosswind, docs/rl/Crosswind_constant_lr).
smpc_gym/Crosswind-v0:
  <<: *ppo_default
  learning_rate: lin_1.78e-4
# Crosswind on layout v1 (379 values): re-tuned there (`smpc-gym tune --algo ppo --env
# Crosswind-v1 --trials 20 --timesteps 120000`, stopped after 17 trials; every trial:
# docs/rl/tuning/ppo_Crosswind_v1.md; best trial 15, 304.9 against 186-241 for the v0 preset
# at the same budget), with the linear decay kept.
smpc_gym/Crosswind-v1:
  <<: *ppo_default
  batch_size: 128
  n_steps: 256
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.98
  clip_range: 0.1
  ent_coef: !!float 5.44e-5
  learning_rate: lin_1.15e-4
  policy_kwargs: "dict(net_arch=[256, 256], log_std_init=-2.0)"
smpc_gym/CurvedRoad-v0:
  <<: *ppo_default
smpc_gym/HighwayReplay-v0:
  <<: *ppo_default
