# SMPC agent presets: each key is a preset name, its mapping the PlannerSettings fields.
smpc_p0.9:
  p: 0.9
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
# real-time: no refinement of OSQP's eps-1e-3 solution (p99 within 5 ms at T = 40 on this
# machine), at the price of up to 5 cm of violation of the tightened constraints and about
# half the closed-loop margin (see README, "solver accuracy")
smpc_realtime:
  p: 0.9
  solver: osqp
  refine_max_iter: 0
