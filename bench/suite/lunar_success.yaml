# LunarLander-v3 (discrete), final-state success: the share of episodes that end at rest on
# the ground (the step that ends a landing pays +100; a crash pays -100).
name: lunar_success
env:
  id: LunarLander-v3
metric:
  components:
    landed: "last(terminated * (reward > 50))"
  aggregator: "landed"
  set_size: 10
train:
  total_steps: 100000
  eval_every: 50000
  eval_sets: 4
