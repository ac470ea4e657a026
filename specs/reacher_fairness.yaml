# Fairness between Reacher-v5's two reward terms: the generalised Gini welfare of the
# discounted distance term and the discounted control term (both ≤ 0). Non-increasing
# weights put more weight on the worse-off objective; cvxpy certifies ρ concave.
name: reacher_fairness
env:
  id: Reacher-v5
metric:
  params: {gamma: 0.99, weights: [0.7, 0.3]}
  components:
    distance: "discounted_sum(info.reward_dist, gamma)"
    control: "discounted_sum(info.reward_ctrl, gamma)"
  aggregator: "ggf(x, weights)"
  set_size: 5
  concave: required
reward:
  # the default decompose: auto gives both components their exact per-step rewards
  # (info.reward_dist, info.reward_ctrl): nothing is learned and the chain rule is the exact
  # gradient of ρ(J); set decompose: learned for the paper's LR4GPM
  decompose: auto
  learning_rate: 0.008
outer:
  batch_sets: 16
  extra_sets: 5
agent:
  params:
    num_steps: 1024
    minibatch_size: 32
    gae_lambda: 0.98
    clip_coef: 0.1
    ent_coef: 0.0001
train:
  total_steps: 200000
  eval_every: 10000
  eval_sets: 5                   # the protocol of docs/RESULTS.md: 5 sets of n_η
