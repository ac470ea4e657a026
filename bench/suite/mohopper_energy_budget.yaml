# MO-Gymnasium mo-hopper-v5, a soft constraint: forward speed less a penalty on the control
# cost beyond a budget (objectives: forward velocity, jump height, minus the control cost).
name: mohopper_energy_budget
code: [mo_gymnasium]
env:
  id: "mo_gymnasium:mo-hopper-v5"
metric:
  params: {budget: 0.05, penalty: 10}
  components:
    forward: "mean(reward[0])"
    energy: "-mean(reward[2])"
  aggregator: "forward - penalty * max(energy - budget, 0)"
  set_size: 5
train:
  total_steps: 100000
  eval_every: 50000
  eval_sets: 4
