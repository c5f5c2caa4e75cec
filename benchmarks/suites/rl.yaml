# The SMPC-vs-RL comparison (docs/rl/README.md) on the nominal scenes: 50 evaluation seeds per cell
# (10 seeds cannot tell 0% from 10%). `smpc-gym bench benchmarks/suites/rl.yaml --workers 2`
# ppo / sac / ppo_lag: the shipped checkpoints trained on each scenario (seed 0 of 3; the
# other seeds are evaluated by benchmarks/bench_rl.py). `+filter`: behind the SMPC safety
# filter (p = 0.9). HighwayReplay_train: the 40 recorded scenes the RL baselines trained on
# (the other 10 are the shift suite's held-out scenes). Write-up: docs/rl/README.md.
name: rl
scenarios: [StaticObstacle, Crosswind, HighwayReplay_train]
agents: [smpc_p0.9, mpc, lane_keeping, ppo, sac, ppo_lag, ppo+filter, sac+filter, lane_keeping+filter]
seeds: {start: 10000, count: 50}
