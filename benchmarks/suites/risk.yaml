# Closed-loop rate against p on the scenes where p makes a difference (envs/scenarios.yaml):
# the deterministic MPC and the SMPC at five risk levels, 200 seeds each; PPO trained on each
# scene (layout v1, 1M env steps; seed 0 of 3) alone and behind the SMPC safety filter.
# `smpc-gym bench benchmarks/suites/risk.yaml --workers 2 --out out/risk`
name: risk
scenarios: [StaticObstacle_noisy, StaticObstacle_bus_gust]
agents: [mpc, smpc_p0.6, smpc_p0.8, smpc_p0.9, smpc_p0.95, smpc_p0.99, ppo, ppo+filter]
seeds: {start: 20000, count: 200}
