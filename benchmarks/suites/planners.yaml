# Planners only, on every scenario including the curved road and live highway-env traffic
# (needs the highway extra). `smpc-gym bench benchmarks/suites/planners.yaml --workers 2`
name: planners
scenarios: [StaticObstacle, Crosswind, Crosswind_bus, CurvedRoad, HighwayReplay, HighwayTraffic]
agents: [smpc_p0.9, smpc_p0.99, smpc_blind, mpc, lane_keeping]
seeds: {start: 10000, count: 10}
