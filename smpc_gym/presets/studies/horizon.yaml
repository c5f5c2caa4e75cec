# smpc-gym study horizon: the full-size configuration behind docs/studies/horizon.md
ps: [0.9, 0.99]
cells: [[StaticObstacle, car], [StaticObstacle, bus], [Crosswind, car], [Crosswind, bus],
        [CurvedRoad, bus]]
seeds: [98000, 98001, 98002, 98003, 98004, 98005, 98006, 98007, 98008, 98009, 98010, 98011,
        98012, 98013, 98014, 98015, 98016, 98017, 98018, 98019]
samples: 1000
workers: 2
