# The search of issue 14 for metricwrap on Iroko (specs/iroko_exact.yaml: the networking
# metric with every component exact, PPO on the chain rule's gradient of ρ(J)). The same
# policy knobs as specs/spaces/iroko_engineered_space.yaml, which searches PPO on Iroko's
# engineered reward with as many trials and steps (a fair search):
#   metricwrap tune specs/iroko_exact.yaml --space specs/spaces/iroko_space.yaml --trials 10 \
#     --set train.total_steps=200000 --set train.eval_every=25000
# σ₀ from 0.03 to 0.2 (the noise caps the metric at 1.43 for σ = 0.2 and 1.68 for σ = 0.1),
# the actor's step, and a bound on each update's KL (a small σ makes the same change of the
# mean a far larger step); the measurements are in docs/RESULTS.md (Iroko, appendix).
description: Iroko, metricwrap on the exact metric — the policy's initial noise and step size
params:
  agent.params.init_log_std: {type: uniform, low: -3.5, high: -1.6}
  agent.params.learning_rate: {type: loguniform, low: 1.0e-4, high: 3.0e-3}
  agent.params.target_kl: {type: categorical, choices: [null, 0.05, 0.1, 0.2, 0.5]}
