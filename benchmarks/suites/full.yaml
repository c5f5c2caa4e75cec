# The full SMPC-vs-RL comparison: every agent on every scenario, 20 evaluation seeds each.
# `smpc-gym bench benchmarks/suites/full.yaml --workers 2`
name: full
scenarios: [StaticObstacle, Crosswind, Crosswind_bus, HighwayReplay, NGSIM, HighwayMerge,
            HighwayMergeReplay, HighwayLaneDrop, HighwayLaneDropReplay]
agents: [smpc_p0.9, smpc_p0.99, smpc_blind, smpc_quadratic, smpc_thesis_open_loop, smpc_realtime, mpc,
         lane_keeping, ppo, sac]
seeds: {start: 10000, count: 20}
# No checkpoint was trained on the bus: the car policies are run on it, explicitly (a transfer
# test, not a like-for-like comparison). RL checkpoints are per env id and none was trained on
# the NGSIM, merge or lane-drop ids: the RL agents skip them. On HighwayReplay PPO is the one
# and SAC are the ones trained on the recording's 40 training scenes (so 10 of the 50 scenes
# are new to them).
checkpoints:
  ppo: {Crosswind_bus: ppo_Crosswind, HighwayReplay: ppo_HighwayReplay_train, NGSIM: skip, HighwayMerge: skip, HighwayMergeReplay: skip,
        HighwayLaneDrop: skip, HighwayLaneDropReplay: skip}
  sac: {Crosswind_bus: sac_Crosswind, HighwayReplay: sac_HighwayReplay_train, NGSIM: skip, HighwayMerge: skip, HighwayMergeReplay: skip,
        HighwayLaneDrop: skip, HighwayLaneDropReplay: skip}
