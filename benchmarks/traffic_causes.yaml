# One line per SMPC failure of the traffic suite (benchmarks/traffic_table.py reads it):
# "<scenario> <seed>": what the trajectory and the plans show.
HighwayReplay_heldout 10033: >-
  while the ego overtakes it at 2 m/s (the passing margin), a recorded car in the left lane
  swerves into the ego's lane at 4.5 m/s across with 1 m between its rear bumper and the ego's
  front; the ego brakes, and its front corner strikes the car's rear 0.55 s later (a front
  strike: the ego's by rule 2). Without the passing rule the ego was alongside the car at
  25 m/s and was struck on its side at the same moment (not at fault).
NGSIM 10022: >-
  1.5 s into the episode, at 1.7 m/s behind a car 6 m ahead, the planner steers hard right
  and the front corner touches the truck alongside in the next lane (the same episode as in
  docs/benchmark.md, section "The SMPC on every NGSIM scene").
