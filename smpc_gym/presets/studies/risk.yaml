# smpc-gym study risk: the full-size configuration behind docs/studies/risk.md
ps: [0.5, 0.7, 0.9, 0.95, 0.99]
distance: 45.0
offset: -0.5
boundary_offset: 1.25
boundary_distances: [20.0, 25.0, 30.0, 40.0, 50.0, 60.0]  # obstacle inside the 80 m horizon
boundary_scales: [1.0, 2.0, 4.0, 8.0]
boundary_ps: [0.5, 0.7, 0.8, 0.9, 0.95, 0.99, 0.995]
