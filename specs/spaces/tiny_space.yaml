# A small search space over specs/tiny.yaml (try: metricwrap tune specs/tiny.yaml
# --space specs/spaces/tiny_space.yaml --trials 3). Keys are dotted spec paths, as in --set.
description: PPO's step size and clipping on the tiny CartPole spec
params:
  agent.params.learning_rate: {type: loguniform, low: 1.0e-4, high: 3.0e-3}
  agent.params.clip_coef: {type: uniform, low: 0.1, high: 0.3}
  agent.params.update_epochs: {type: int, low: 1, high: 3}
  agent.params.activation: {type: categorical, choices: [tanh, relu]}
