# Scenario presets: each key a name, with the registered id and gymnasium.make overrides.
StaticObstacle:
  id: smpc_gym/StaticObstacle-v0
Crosswind:
  id: smpc_gym/Crosswind-v0
Crosswind_bus:
  id: smpc_gym/Crosswind-v0
  kwargs: {vehicle: bus}
CurvedRoad:
  id: smpc_gym/CurvedRoad-v0
HighwayReplay:
  id: smpc_gym/HighwayReplay-v0
# the recording's first 40 scenes (RL trains and is evaluated nominally on them) and the last 10
HighwayReplay_train:
  id: smpc_gym/HighwayReplay-v0
  kwargs: {episodes: train}
HighwayReplay_heldout:
  id: smpc_gym/HighwayReplay-v0
  kwargs: {episodes: heldout}
HighwayTraffic:
  id: smpc_gym/HighwayTraffic-v0
NGSIM:
  id: smpc_gym/NGSIM-v0
HighwayMerge:
  id: smpc_gym/HighwayMerge-v0
HighwayMergeReplay:
  id: smpc_gym/HighwayMergeReplay-v0
HighwayLaneDrop:
  id: smpc_gym/HighwayLaneDrop-v0
HighwayLaneDropReplay:
  id: smpc_gym/HighwayLaneDropReplay-v0
