# Pendulum-v1, entropic risk of the discounted return, (1/β)·log E[exp(β·R)], risk-averse;
# β small enough that exp(β·R) stays in range on Pendulum's returns (≈ -1500 … 0).
name: pendulum_entropic
env:
  id: Pendulum-v1
metric:
  catalog: risk_sensitive
  params: {beta: -0.002, gamma: 0.99}
  set_size: 10
train:
  total_steps: 60000
  eval_every: 20000
  eval_sets: 4
