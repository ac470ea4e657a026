# Risk-averse Reacher-v5: the entropic risk (1/β)·log E[exp(β·return)] with β = −0.1.
# ν = exp(β·Σ γ^t r_t), ρ = (1/β)·log(x); for β < 0 cvxpy certifies ρ as convex in x
# (ρ is still the right objective: it is increasing in every return).
name: reacher_risk
env:
  id: Reacher-v5
metric:
  catalog: risk_sensitive
  params: {beta: -0.1, gamma: 0.99}
  set_size: 10
reward:
  learning_rate: 0.008
  aggregator: {family: known_form}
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
