# Swimmer-v5, distance per effort: forward distance over (1 + the summed squared torque).
name: swimmer_ratio
env:
  id: Swimmer-v5
metric:
  components:
    distance: "0.04 * sum(info.x_velocity)"   # metres: x velocity × dt (0.04 s)
    effort: "sum(square(action[0]) + square(action[1])) / 1000"
  aggregator: "distance / (1 + effort)"
  set_size: 5
train:
  total_steps: 100000
  eval_every: 50000
  eval_sets: 4
