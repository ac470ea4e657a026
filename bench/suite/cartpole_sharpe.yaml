# CartPole-v1, Sharpe ratio of the episode return (the +1 keeps it finite once every episode
# lasts the full 500 steps).
name: cartpole_sharpe
env:
  id: CartPole-v1
metric:
  components:
    ret: "sum(reward)"
    ret2: "square(sum(reward))"
  aggregator: "ret / sqrt(max(ret2 - square(ret), 0) + 1)"
  set_size: 10
train:
  total_steps: 30000
  eval_every: 10000
  eval_sets: 4
