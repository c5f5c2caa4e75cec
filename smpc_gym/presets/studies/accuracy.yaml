# smpc-gym study accuracy: the full-size configuration behind docs/studies/accuracy.md
scenarios: [StaticObstacle, Crosswind]
refine_budgets: [0, 100, 250, 500]
seeds: [10000, 10001, 10002, 10003, 10004]
p: 0.9
solvers: [piqp, hybrid, daqp]
