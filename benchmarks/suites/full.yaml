# The full SMPC-vs-RL comparison: every agent on every scenario that has RL checkpoints,
# 20 evaluation seeds each. `smpc-gym bench benchmarks/suites/full.yaml --workers 2`
name: full
scenarios: [StaticObstacle, Crosswind, Crosswind_bus, HighwayReplay]
agents: [smpc_p0.9, smpc_p0.99, smpc_blind, smpc_quadratic, smpc_thesis_open_loop, smpc_realtime, mpc,
         lane_keeping, ppo, sac]
seeds: {start: 10000, count: 20}
# No checkpoint was trained on the bus: the car policies are run on it, explicitly (a transfer
# test, not a like-for-like comparison).
checkpoints:
  ppo: {Crosswind_bus: ppo_Crosswind}
  sac: {Crosswind_bus: sac_Crosswind}
