# CartPole-v1, scored episode by episode (n_η = 1): the log of how long the pole stays up plus
# the log of how close to the centre the cart stays (|x| = 2.4 ends the episode).
name: cartpole_episode
env:
  id: CartPole-v1
metric:
  components:
    steps: "length()"
    drift: "mean(abs(obs[0]))"
  aggregator: "log(steps) + log(1 - drift / 2.4)"
  set_size: 1
train:
  total_steps: 30000
  eval_every: 10000
  eval_sets: 40
