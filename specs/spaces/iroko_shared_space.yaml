# The fair search of issue 14 on make run's env and policy before per-host credit
# (specs/iroko_shared.yaml: one actor shared by every host, on `observation: hosts`), for LR4GPM with the hybrid reward (throughput exact,
# r_ψ learns the delay, ρ̂ of the declared ρ; the --set values below). The same policy knobs,
# trials and steps as specs/spaces/iroko_shared_engineered_space.yaml, which searches PPO on
# Iroko's engineered reward (`python -m bench.iroko_tune --shared --trials N` runs both):
#   metricwrap tune specs/iroko_shared.yaml --space specs/spaces/iroko_shared_space.yaml --trials 5 \
#     --set 'metric.components={throughput: "8e-6 * mean(info.bytes_delivered / info.interval_s)", delay: "1000 * sum(info.delay_bytes) / max(sum(info.bytes_delivered), 1)"}' \
#     --set 'metric.aggregator=log(throughput) - delta * log(delay)' \
#     --set outer.candidates=8 --set outer.selection_budget=0.2 --set outer.selection_reuse=true \
#     --set reward.aggregator.family=known_form --set reward.fit_loss=rrd
# The spec's own values (lr 3e-4, σ₀ e^-2.3 = 0.10, target_kl 0.1, γ 0.95) are trial 0.
description: Iroko on make run's policy — the actor's step, its initial noise, the KL bound and γ
params:
  agent.params.learning_rate: {type: loguniform, low: 1.0e-4, high: 1.0e-3}
  agent.params.init_log_std: {type: uniform, low: -3.0, high: -1.6}
  agent.params.target_kl: {type: categorical, choices: [null, 0.05, 0.1, 0.2]}
  agent.params.gamma: {type: categorical, choices: [0.9, 0.95, 0.99]}
