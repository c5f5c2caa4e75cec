# Distribution shift: conditions never seen in training. The RL agents keep the policies
# trained on the nominal scene (mapped below), the SMPC keeps its settings.
# `smpc-gym bench benchmarks/suites/rl_shift.yaml --workers 2 --out out/rl_shift`
name: rl_shift
scenarios:
  - StaticObstacle_bus: {id: smpc_gym/StaticObstacle-v0, kwargs: {vehicle: bus}}
  - Crosswind_bus: {id: smpc_gym/Crosswind-v0, kwargs: {vehicle: bus}}
  # crosswind x 1.5: mean, gusts, edges and turbulence (the forecast's errors unchanged)
  - Crosswind_wind1.5:
      id: smpc_gym/Crosswind-v0
      kwargs:
        wind:
          mean: 1.5
          turbulence_std: 2.25
          components:
            - {kind: edge, s0: 120.0, length: 10.0, amplitude: 13.5}
            - {kind: gust, s0: 220.0, length: 40.0, amplitude: 9.0}
            - {kind: edge, s0: 380.0, length: 10.0, amplitude: -13.5}
  # detection noise x 2 (offsets and per-step jitter, s and e_y)
  - StaticObstacle_detection2:
      id: smpc_gym/StaticObstacle-v0
      kwargs: {detection: {offset_std_s: 1.0, offset_std_ey: 0.3, jitter_std_s: 0.6, jitter_std_ey: 0.2}}
  - Crosswind_detection2:
      id: smpc_gym/Crosswind-v0
      kwargs: {detection: {offset_std_s: 1.0, offset_std_ey: 0.3, jitter_std_s: 0.6, jitter_std_ey: 0.2}}
  # the 10 recorded scenes the RL baselines never trained on (HighwayReplay_train: the other 40)
  - HighwayReplay_heldout
agents: [smpc_p0.9, mpc, lane_keeping, ppo, sac, ppo_lag, ppo+filter, lane_keeping+filter]
seeds: {start: 10000, count: 50}
checkpoints:
  ppo: {StaticObstacle_bus: ppo_StaticObstacle, Crosswind_bus: ppo_Crosswind,
        Crosswind_wind1.5: ppo_Crosswind, StaticObstacle_detection2: ppo_StaticObstacle,
        Crosswind_detection2: ppo_Crosswind, HighwayReplay_heldout: ppo_HighwayReplay_train}
  sac: {StaticObstacle_bus: sac_StaticObstacle, Crosswind_bus: sac_Crosswind,
        Crosswind_wind1.5: sac_Crosswind, StaticObstacle_detection2: sac_StaticObstacle,
        Crosswind_detection2: sac_Crosswind, HighwayReplay_heldout: sac_HighwayReplay_train}
  ppo_lag: {StaticObstacle_bus: ppo_lag_StaticObstacle, Crosswind_bus: ppo_lag_Crosswind,
            Crosswind_wind1.5: ppo_lag_Crosswind, StaticObstacle_detection2: ppo_lag_StaticObstacle,
            Crosswind_detection2: ppo_lag_Crosswind,
            HighwayReplay_heldout: ppo_lag_HighwayReplay_train}
