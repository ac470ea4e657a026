name: driving
description:
code: []
env:
  id: metricwrap/DrivingLoop-v0
  kwargs:
    longitudinal: true
    vehicles_count: 3
    laps: 1
  num_envs: 1
  vectorization: sync
  max_episode_steps:
  wrappers: []
metric:
  catalog:
  params:
    max_steps: 600
    alpha: 0.4
    beta: 0.1
    gamma: 0.5
  components:
    safe: sum(info.lap_complete * (1 - info.crashed) * info.on_road)
    time: length()
    lane: mean(info.lane_offset) / last(info.half_road_width)
    distance: 100 * sum(info.progress_delta / info.route_length)
  aggregator: alpha * safe * (1 - time / max_steps) + beta * (1 - lane) + gamma 
    * distance / 100
  dim:
  set_size: 5
  concave: report
reward:
  dim:
  hidden_sizes:
  - 256
  - 256
  activation: relu
  learning_rate: 0.0051
  gamma:
  updates: 50
  aggregator:
    family: known_form
  use_target: true
  target_rate: 0.1
  target_mix: 0.5
  diversity:
    weight: 0.43
    distance: l2
  decompose: auto
  fit_loss: rrd
  rrd:
    subsequence: 32
    weight: 1.0
outer:
  batch_sets: 64
  extra_sets: 20
  candidates: 3
  candidate_data: rollout
  selection_budget: 0.2
  selection_reuse: true
  new_trajectories: 5
  replay_capacity: 2048
  initial_trajectories:
  initial_steps:
  inner_iterations: 2
  rollout_trajectories: true
  candidate_episodes: true
agent:
  backend: ppo
  params:
    learning_rate: 0.0001
    critic_learning_rate: 0.0003
    hidden_sizes:
    - 128
    - 128
    num_steps: 2048
    update_epochs: 5
    minibatch_size: 128
    gamma: 0.99
    gae_lambda: 0.99
    clip_coef: 0.4
    ent_coef: 1e-05
train:
  method: lr4gpm
  engineered_reward:
  total_steps: 300000
  seed: 3
  eval_every: 25000
  eval_sets: 5
  checkpoint_every: 1
  out: runs
  torch_threads: 1
