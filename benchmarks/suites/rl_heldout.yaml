# The SMPC-vs-RL comparison on seeds no training, tuning or evaluation curve used (96000+):
# the return / at-fault view of docs/rl/README.md ("Return against risk"). The RL agents are
# the shipped checkpoints trained on each scene (seed 0 of 3). The recorded traffic scenes'
# held-out views (HighwayReplay_heldout, HighwayMergeReplay_heldout,
# HighwayLaneDropReplay_heldout) are in benchmarks/suites/traffic.yaml.
# `smpc-gym bench benchmarks/suites/rl_heldout.yaml --workers 2 --out out/rl_heldout`
name: rl_heldout
scenarios: [StaticObstacle, Crosswind]
agents: [smpc_p0.9, mpc, lane_keeping, ppo, sac, ppo_lag, ppo+filter, sac+filter]
seeds: {start: 96000, count: 50}
