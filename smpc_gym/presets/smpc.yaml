# SMPC agent presets: each key is a preset name, its mapping the PlannerSettings fields.
smpc_p0.6:
  p: 0.6
smpc_p0.8:
  p: 0.8
smpc_p0.9:
  p: 0.9
smpc_p0.95:
  p: 0.95
smpc_p0.99:
  p: 0.99
smpc_blind:
  p: 0.9
  wind_aware: false
smpc_quadratic:
  p: 0.9
  form: quadratic
smpc_thesis_open_loop:
  p: 0.9
  model: lpv_euler
  feedback: false
mpc:
  p: 0.5
  noise_scale: 0.0
# real-time: OSQP's eps-1e-3 solution used as it comes, no refinement: a bounded step time, at
# the price of plans that may break the tightened constraints by what OSQP's relative
# tolerance leaves, and less closed-loop margin (PlannerSettings.refine_max_iter; measured in
# docs/performance.md, section "Solver accuracy and the closed-loop margin")
smpc_realtime:
  p: 0.9
  solver: osqp
  refine_max_iter: 0
