# InvertedPendulum-v5, final-state success: the share of episodes that reach the 1000-step
# limit with the pole still up.
name: invpend_success
env:
  id: InvertedPendulum-v5
metric:
  components:
    balanced: "last(truncated)"
  aggregator: "balanced"
  set_size: 10
train:
  total_steps: 50000
  eval_every: 25000
  eval_sets: 4
