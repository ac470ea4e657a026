# The fair search of issue 14's baseline on make run's env and policy before per-host credit
# (specs/iroko_shared.yaml): PPO on Iroko's engineered reward, ω the weight of its queue
# penalty (best over ω, as in the paper), the same policy knobs, trials and steps as
# specs/spaces/iroko_shared_space.yaml:
#   metricwrap tune specs/iroko_shared.yaml --space specs/spaces/iroko_shared_engineered_space.yaml \
#     --trials 5 --set train.method=ppo
# Scored on the spec's metric, as every method is. Trial 0 is the spec's own values with the
# env's default ω = 1 (`python -m bench.iroko_tune --shared` queues it: the spec leaves ω out).
description: Iroko on make run's policy, PPO on the engineered reward — ω and the policy knobs
params:
  env.kwargs.omega: {type: categorical, choices: [0.25, 0.5, 1.0, 2.0]}
  agent.params.learning_rate: {type: loguniform, low: 1.0e-4, high: 1.0e-3}
  agent.params.init_log_std: {type: uniform, low: -3.0, high: -1.6}
  agent.params.target_kl: {type: categorical, choices: [null, 0.05, 0.1, 0.2]}
  agent.params.gamma: {type: categorical, choices: [0.9, 0.95, 0.99]}
