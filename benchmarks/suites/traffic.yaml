# Every traffic scene, live and replayed, 50 evaluation seeds per cell: the planners, the lane
# keeper, and the RL baselines where a checkpoint exists. The replayed highway, merge and
# lane-drop recordings hold 50 scenes each; RL trained on the first 40 (the `_train` presets)
# and is evaluated on the other 10 (`_heldout`): PPO and SAC on all three recordings,
# PPO-Lagrangian on the highway recording. PPO and SAC also trained on NGSIM_US101's first 35
# episodes and are evaluated on its last 8 (NGSIM_US101_heldout). No RL agent is trained on
# the live highway, merge and lane-drop scenes nor on the short NGSIM scene: there the RL
# agents and their filtered versions are skipped.
# `smpc-gym bench benchmarks/suites/traffic.yaml --workers 2`; the SMPC's cells on the four ramp
# scenes also ran 60 seeds (`--envs HighwayMerge,HighwayMergeReplay,HighwayLaneDrop,
# HighwayLaneDropReplay --agents smpc_p0.9 --episodes 60`): 0 of 50 bounds a rate only below 7.1 %.
name: traffic
scenarios: [HighwayMerge, HighwayMergeReplay, HighwayMergeReplay_heldout, HighwayLaneDrop,
            HighwayLaneDropReplay, HighwayLaneDropReplay_heldout, HighwayReplay_heldout,
            HighwayTraffic, NGSIM, NGSIM_US101, NGSIM_US101_heldout]
agents: [smpc_p0.9, mpc, lane_keeping, ppo, sac, ppo_lag, ppo+filter, sac+filter]
seeds: {start: 10000, count: 50}
checkpoints:
  ppo: {HighwayMerge: skip, HighwayMergeReplay: skip, HighwayLaneDrop: skip,
             HighwayLaneDropReplay: skip, HighwayTraffic: skip, NGSIM: skip, NGSIM_US101: skip,
             HighwayReplay_heldout: ppo_HighwayReplay_train,
             HighwayMergeReplay_heldout: ppo_HighwayMergeReplay_train,
             HighwayLaneDropReplay_heldout: ppo_HighwayLaneDropReplay_train,
             NGSIM_US101_heldout: ppo_NGSIM_US101_train}
  sac: {HighwayMerge: skip, HighwayMergeReplay: skip, HighwayLaneDrop: skip,
             HighwayLaneDropReplay: skip, HighwayTraffic: skip, NGSIM: skip, NGSIM_US101: skip,
             HighwayMergeReplay_heldout: sac_HighwayMergeReplay_train,
             HighwayLaneDropReplay_heldout: sac_HighwayLaneDropReplay_train,
             HighwayReplay_heldout: sac_HighwayReplay_train,
             NGSIM_US101_heldout: sac_NGSIM_US101_train}
  ppo_lag: {HighwayMerge: skip, HighwayMergeReplay: skip, HighwayLaneDrop: skip,
            HighwayLaneDropReplay: skip, HighwayTraffic: skip, NGSIM: skip, NGSIM_US101: skip,
            HighwayMergeReplay_heldout: skip, HighwayLaneDropReplay_heldout: skip,
            HighwayReplay_heldout: ppo_lag_HighwayReplay_train, NGSIM_US101_heldout: skip}
  ppo+filter: {HighwayMerge: skip, HighwayMergeReplay: skip, HighwayLaneDrop: skip,
               HighwayLaneDropReplay: skip, HighwayTraffic: skip, NGSIM: skip,
               NGSIM_US101: skip}
  sac+filter: {HighwayMerge: skip, HighwayMergeReplay: skip, HighwayLaneDrop: skip,
               HighwayLaneDropReplay: skip, HighwayTraffic: skip, NGSIM: skip,
               NGSIM_US101: skip}
