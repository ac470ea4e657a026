name: driving_rg2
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
  catalog: driving
  params:
    max_steps: 600
  components: {}
  aggregator:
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
    family: polynomial
    degree: 2
  use_target: true
  target_rate: 0.1
  target_mix: 0.5
  diversity:
    weight: 0.43
    distance: l2
  decompose: auto
  fit_loss: sets
  rrd:
    subsequence: 32
    weight: 1.0
outer:
  batch_sets: 64
  extra_sets: 20
  candidates: 3
  candidate_data: rollout
  selection_budget:
  selection_reuse: false
  new_trajectories: 5
  replay_capacity: 2048
  initial_trajectories: 64
  initial_steps:
  inner_iterations: 2
  rollout_trajectories: true
  candidate_episodes: false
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
  method: ppo
  engineered_reward: 0.1 * info.speed * cos(info.heading_error) - 0.5 * 
    (info.lane_offset / info.half_lane_width) ** 2 - 10 * max(info.crashed, 1 - 
    info.on_road)
  total_steps: 300000
  seed: 2
  eval_every: 25000
  eval_sets: 5
  checkpoint_every: 1
  out: runs
  torch_threads: 1
