# The fair search of issue 14 on the driving loop: the same policy knobs, trials and steps for
# metricwrap's LR4GPM (specs/driving.yaml: time, distance and safe exact, r_ψ learns the lane
# offset) and for PPO on the best engineered reward at 300k (specs/driving_rg2.yaml):
#   metricwrap tune specs/driving.yaml --space specs/spaces/driving_space.yaml --trials 8 \
#     --set train.total_steps=100000 --set train.eval_every=25000
#   metricwrap tune specs/driving_rg2.yaml --space specs/spaces/driving_space.yaml --trials 8 \
#     --set train.total_steps=100000 --set train.eval_every=25000
# (`python -m bench.driving_tune` runs both, a few trials of each in turn). Both specs carry the
# paper's PPO column (l_a 1e-4, clip 0.4, ent 1e-5, 5 epochs, λ 0.99): the ranges span it.
description: driving loop — the policy's step, clipping, entropy bonus, epochs and GAE λ
params:
  agent.params.learning_rate: {type: loguniform, low: 3.0e-5, high: 1.0e-3}
  agent.params.clip_coef: {type: categorical, choices: [0.1, 0.2, 0.4]}
  agent.params.ent_coef: {type: loguniform, low: 1.0e-6, high: 1.0e-2}
  agent.params.update_epochs: {type: int, low: 3, high: 10}
  agent.params.gae_lambda: {type: categorical, choices: [0.9, 0.95, 0.99]}
