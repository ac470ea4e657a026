# MO-Gymnasium mo-mountaincar-v0, Tchebycheff scalarisation towards the ideal point (1, 1, 1)
# of three normalised objectives: time, reverse-thrust and forward-thrust penalties (each -1 a
# step; 200-step episodes).
name: momc_tchebycheff
code: [mo_gymnasium]
env:
  id: "mo_gymnasium:mo-mountaincar-v0"
metric:
  params: {w: [0.5, 0.25, 0.25]}
  components:
    time: "1 + sum(reward[0]) / 200"
    reverse: "1 + sum(reward[1]) / 200"
    forward: "1 + sum(reward[2]) / 200"
  aggregator: "-max(w[0] * (1 - time), w[1] * (1 - reverse), w[2] * (1 - forward))"
  set_size: 10
train:
  total_steps: 60000
  eval_every: 30000
  eval_sets: 4
