# smpc-gym study uncertainty: the full-size configuration behind docs/studies/uncertainty.md
scales: [0.5, 1.0, 2.0, 4.0]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
p: 0.9
leads: [10, 20]
