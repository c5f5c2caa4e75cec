# The one-seed bench of the shipped PPO and SAC checkpoints on the nominal scenes whose rows
# tests/data/shipped_rl_bench_rows.json records (tests/test_rl.py re-runs it; regenerate the rows
# with `python benchmarks/shipped_checkpoint_table.py --bench-rows tests/data/shipped_rl_bench_rows.json`).
name: rlref
scenarios: [StaticObstacle, Crosswind, HighwayReplay_train]
agents: [ppo, sac]
seeds: [10000]
