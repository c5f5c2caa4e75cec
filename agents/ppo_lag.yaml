# PPO-Lagrangian (PPO on r - lambda * cost, smpc_gym/agents/lagrangian.py): the PPO preset
# plus the multiplier's settings. cost_budget 0: the SMPC at p = 0.9 has a mean episode cost of
# 0.0 on StaticObstacle and Crosswind and 0.05 on HighwayReplay (20 validation seeds).
# PPO hyperparameters in rl-zoo format (hyperparams/ppo.yml): one key per env id plus default.
# Read by `smpc-gym train --algo ppo_lag` and by rl_zoo3 (`--conf-file agents/ppo.yaml`).
# Tuned by `smpc-gym tune --algo ppo --env Crosswind --trials 10 --timesteps 120000` (Optuna
# TPE + median pruner, 11 trials of 120k env steps on Crosswind-v0, objective: mean return of
# the last 3 evaluations on validation seeds 20000-20009; best trial 304 against 54-266 for the
# others and about 190 for the previous preset at 150k). Search space: smpc_gym/agents/tuning.py.
default: &ppo_lag_default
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
  lagrangian: "dict(cost_budget=0.0, k_i=0.02, k_p=0.05, k_d=0.0, lambda_max=10.0)"
smpc_gym/StaticObstacle-v0:
  <<: *ppo_lag_default
smpc_gym/Crosswind-v0:
  <<: *ppo_lag_default
smpc_gym/CurvedRoad-v0:
  <<: *ppo_lag_default
smpc_gym/HighwayReplay-v0:
  <<: *ppo_lag_default
