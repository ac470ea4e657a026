# MO-Gymnasium four-room-v0, log (Nash) welfare over the three kinds of goal collected.
name: fourroom_logwelfare
code: [mo_gymnasium]
env:
  id: "mo_gymnasium:four-room-v0"
metric:
  components:
    blue: "sum(reward[0])"
    green: "sum(reward[1])"
    red: "sum(reward[2])"
  aggregator: "log(0.1 + blue) + log(0.1 + green) + log(0.1 + red)"
  set_size: 10
  concave: required
train:
  total_steps: 30000
  eval_every: 10000
  eval_sets: 4
