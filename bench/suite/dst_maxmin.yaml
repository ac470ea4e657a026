# MO-Gymnasium deep-sea-treasure-v0, max-min of two normalised objectives: treasure (the
# largest is 23.7) and speed (1 at once, 0 at 19 steps, the largest treasure's distance).
name: dst_maxmin
code: [mo_gymnasium]
env:
  id: "mo_gymnasium:deep-sea-treasure-v0"
metric:
  components:
    treasure: "sum(reward[0]) / 23.7"
    speed: "1 + sum(reward[1]) / 19"
  aggregator: "min(treasure, speed)"
  set_size: 5
train:
  total_steps: 30000
  eval_every: 10000
  eval_sets: 8
