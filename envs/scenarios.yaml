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
HighwayMerge:
  id: smpc_gym/HighwayMerge-v1
HighwayMergeReplay:
  id: smpc_gym/HighwayMergeReplay-v1
HighwayLaneDrop:
  id: smpc_gym/HighwayLaneDrop-v1
HighwayLaneDropReplay:
  id: smpc_gym/HighwayLaneDropReplay-v1
