# smpc-gym study crosswind: the full-size configuration behind docs/studies/crosswind.md
vehicles: [car_understeer, car_neutral, car_oversteer, bus]
cp_ahead: [false, true]
profiles: [gust, bridge_exit]
seeds: [0, 1, 2]
steps: 280
