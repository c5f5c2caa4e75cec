# smpc-gym study forms: the full-size configuration behind docs/studies/forms.md
distances: [30.0, 45.0, 60.0]
offsets: [0.0, -0.6]
p: 0.9
rh_seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
