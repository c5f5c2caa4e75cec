# One line per SMPC failure of the traffic suite (benchmarks/traffic_table.py reads it):
# "<scenario> <seed>": what the trajectory and the plans show.
HighwayLaneDrop 10043: >-
  a highway-env car from the left lane cuts into the ego's lane 11-14 m ahead where the taper
  ends (4 m/s sideways, 8 m/s slower); the plans fall below p and steer right into the closing
  lane, and the ego leaves the road at s = 262 m.
NGSIM 10022: >-
  1.5 s into the episode, at 1.7 m/s behind a car 6 m ahead, the planner steers hard right
  and the front corner touches the truck alongside in the next lane (the same episode as in
  docs/benchmark.md, section "The SMPC on every NGSIM scene").
