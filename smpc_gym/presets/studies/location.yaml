# smpc-gym study location: the full-size configuration behind docs/studies/location.md
distances: [25.0, 35.0, 45.0, 55.0, 65.0]
offsets: [0.0, -0.5, -1.0]
p: 0.95
