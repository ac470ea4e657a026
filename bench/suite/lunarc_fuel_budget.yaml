# LunarLanderContinuous (LunarLander-v3, continuous=True), a soft constraint: the return (in
# hundreds) less a penalty on every main-engine step beyond a budget of 100 per episode.
name: lunarc_fuel_budget
env:
  id: LunarLander-v3
  kwargs: {continuous: true}
metric:
  params: {budget: 100, penalty: 0.02}
  components:
    ret: "sum(reward) / 100"
    burn: "sum(action[0] > 0)"      # the main engine fires where action[0] > 0
  aggregator: "ret - penalty * max(burn - budget, 0)"
  set_size: 10
train:
  total_steps: 100000
  eval_every: 50000
  eval_sets: 4
