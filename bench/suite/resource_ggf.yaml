# MO-Gymnasium resource-gathering-v0, generalised Gini welfare over gold, gems and survival
# (an enemy attack costs -1 and ends the episode), the worst-off objective weighted most.
name: resource_ggf
code: [mo_gymnasium]
env:
  id: "mo_gymnasium:resource-gathering-v0"
metric:
  params: {weights: [0.6, 0.3, 0.1]}
  components:
    gold: "sum(reward[1])"
    gem: "sum(reward[2])"
    safe: "1 + sum(reward[0])"
  aggregator: "ggf(x, weights)"
  set_size: 10
  concave: required
train:
  total_steps: 30000
  eval_every: 10000
  eval_sets: 4
