# MountainCarContinuous-v0, goal per fuel: the rate of reaching the flag over the fuel spent,
# fuel in the env's own units (0.1 · Σ a², what its reward charges).
name: mcc_goal_per_fuel
env:
  id: MountainCarContinuous-v0
metric:
  components:
    goal: "last(next_obs[0] >= 0.45)"
    fuel: "0.1 * sum(square(action[0]))"
  aggregator: "goal / (1 + fuel)"
  set_size: 10
train:
  total_steps: 50000
  eval_every: 25000
  eval_sets: 4
