# Acrobot-v1, risk-averse: the mean return minus one standard deviation of it, estimated from
# each set's first two moments, ν = (R, R²).
name: acrobot_risk
env:
  id: Acrobot-v1
metric:
  params: {lam: 1.0}
  components:
    ret: "sum(reward)"             # -1 a step until the tip swings up; episodes end at 500
    ret2: "square(sum(reward))"
  aggregator: "ret - lam * sqrt(max(ret2 - square(ret), 0))"
  set_size: 10
train:
  total_steps: 30000
  eval_every: 10000
  eval_sets: 4
