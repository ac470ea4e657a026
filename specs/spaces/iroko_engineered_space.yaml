# The search of issue 14 for the baseline: PPO on Iroko's engineered reward (ω the weight of
# its queue penalty, best over ω as in the paper), the same policy knobs, trials and steps as
# specs/spaces/iroko_space.yaml:
#   metricwrap tune specs/iroko_exact.yaml --space specs/spaces/iroko_engineered_space.yaml \
#     --trials 10 --set train.method=ppo --set train.total_steps=200000 \
#     --set train.eval_every=25000
# Scored on the spec's metric, as every method is.
description: Iroko, PPO on the engineered reward — ω, the policy's initial noise and step size
params:
  env.kwargs.omega: {type: categorical, choices: [0.25, 0.5, 1.0, 2.0]}
  agent.params.init_log_std: {type: uniform, low: -3.5, high: -1.6}
  agent.params.learning_rate: {type: loguniform, low: 1.0e-4, high: 3.0e-3}
  agent.params.target_kl: {type: categorical, choices: [null, 0.05, 0.1, 0.2, 0.5]}
