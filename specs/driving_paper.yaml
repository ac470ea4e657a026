# The driving loop (metricwrap/DrivingLoop-v0 over highway-env's racetrack, with traffic) and the
# DAI-2020 competition score: 0.4·A·(1 − B/B_max) + 0.1·(1 − C/W_road) + 0.5·D/L_route
# (A: lap finished without crash or leaving the road; B: steps; C: mean distance to the lane
# centre; D: distance along the route) from the catalog's driving metric.
# Hyperparameters: the paper's LR4GPM table (SMARTS column), except where noted: the paper's
# LR4GPM, every component learned, kept for the results page's paper-faithful rows
# (specs/driving.yaml is metricwrap's: time, distance and safe exact, the lane offset learned).
name: driving_paper
env:
  id: metricwrap/DrivingLoop-v0
  kwargs: {longitudinal: true, vehicles_count: 3, laps: 1}
  num_envs: 1
metric:
  catalog: driving
  params: {max_steps: 600}     # B_max: the env's time limit (120 s at 5 Hz)
  set_size: 5                  # n_η (the paper: 20; every candidate evaluation costs n_η episodes)
reward:
  decompose: learned           # the paper's LR4GPM: r_ψ learns every component (under the
                               # default auto, time = length() gets r_t = 1 exactly)
  hidden_sizes: [256, 256]     # NET_r
  learning_rate: 0.0051        # l_r
  updates: 50                  # H
  diversity: {weight: 0.43, distance: l2}   # λ_RD
outer:
  batch_sets: 64               # n_B
  extra_sets: 20               # K
  candidates: 3                # m (the paper: 16; each candidate evaluation costs n_η episodes)
  candidate_data: rollout
  new_trajectories: 5          # n_E (the paper: 20; = n_η: the winner's evaluation episodes,
                               # and the training rollouts' episodes also go to 𝔅)
  replay_capacity: 2048        # n_𝔅
  initial_trajectories: 64
  inner_iterations: 2
  # the selection these results ran with (metricwrap's defaults race the candidates
  # within 20 % of the steps and reuse the winner's episodes: docs/authoring-specs.md)
  selection_budget: null      # n_η fresh episodes per candidate, n_E of the winner
  selection_reuse: false
  candidate_episodes: false
agent:
  backend: ppo
  params:
    learning_rate: 0.0001          # l_a
    critic_learning_rate: 0.0003   # l_c
    hidden_sizes: [128, 128]
    num_steps: 2048                # n_H (the paper: 4096)
    update_epochs: 5
    minibatch_size: 128
    gamma: 0.99
    gae_lambda: 0.99
    clip_coef: 0.4
    ent_coef: 0.00001
train:
  total_steps: 300000
  eval_every: 15000
  eval_sets: 5                   # the protocol of docs/RESULTS.md: 5 sets of n_η
