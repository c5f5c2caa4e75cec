# Scenario presets: each key a name, with the registered id and gymnasium.make overrides.
StaticObstacle:
  id: smpc_gym/StaticObstacle-v1
Crosswind:
  id: smpc_gym/Crosswind-v1
Crosswind_bus:
  id: smpc_gym/Crosswind-v1
  kwargs: {vehicle: bus}
CurvedRoad:
  id: smpc_gym/CurvedRoad-v1
HighwayReplay:
  id: smpc_gym/HighwayReplay-v1
# the recording's first 40 scenes (RL trains and is evaluated nominally on them) and the last 10
HighwayReplay_train:
  id: smpc_gym/HighwayReplay-v1
  kwargs: {episodes: train}
HighwayReplay_heldout:
  id: smpc_gym/HighwayReplay-v1
  kwargs: {episodes: heldout}
HighwayTraffic:
  id: smpc_gym/HighwayTraffic-v1
NGSIM:
  id: smpc_gym/NGSIM-v1
# US-101, 16.6 s: episodes of 15 s or more in which a lane keeper that ignores traffic comes
# within 0.7 s of a recorded vehicle ahead
NGSIM_US101:
  id: smpc_gym/NGSIM_US101-v1
# its 43 episodes split as the highway recordings': the first 35 for RL training, the last 8
# held out
NGSIM_US101_train:
  id: smpc_gym/NGSIM_US101-v1
  kwargs: {episodes: train}
NGSIM_US101_heldout:
  id: smpc_gym/NGSIM_US101-v1
  kwargs: {episodes: heldout}
HighwayMerge:
  id: smpc_gym/HighwayMerge-v1
HighwayMergeReplay:
  id: smpc_gym/HighwayMergeReplay-v1
# the merge and lane-drop recordings split as HighwayReplay's: the first 40 scenes for RL
# training, the last 10 held out
HighwayMergeReplay_train:
  id: smpc_gym/HighwayMergeReplay-v1
  kwargs: {episodes: train}
HighwayMergeReplay_heldout:
  id: smpc_gym/HighwayMergeReplay-v1
  kwargs: {episodes: heldout}
HighwayLaneDrop:
  id: smpc_gym/HighwayLaneDrop-v1
HighwayLaneDropReplay:
  id: smpc_gym/HighwayLaneDropReplay-v1
HighwayLaneDropReplay_train:
  id: smpc_gym/HighwayLaneDropReplay-v1
  kwargs: {episodes: train}
HighwayLaneDropReplay_heldout:
  id: smpc_gym/HighwayLaneDropReplay-v1
  kwargs: {episodes: heldout}
# Scenes where p makes a difference (the deterministic MPC is hit or leaves its bounds in more
# than a tenth of the episodes): a stopped car detected with a large lateral error (0.5 m
# per-episode offset std), and the bus passing it in a strong gust of uncertain place and size.
StaticObstacle_noisy:
  id: smpc_gym/StaticObstacle-v1
  kwargs: {detection: {offset_std_ey: 0.5}}
StaticObstacle_bus_gust:
  id: smpc_gym/StaticObstacle-v1
  kwargs:
    vehicle: bus
    wind: {mean: 0.0, components: [{kind: gust, s0: 70.0, length: 40.0, amplitude: 8.0}],
           turbulence_std: 1.5, forecast_bias_std: 1.5, forecast_location_std: 10.0,
           forecast_error_growth: 0.3, random_sign: true}
