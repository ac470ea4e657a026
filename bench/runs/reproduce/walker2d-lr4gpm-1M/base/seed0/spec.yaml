name: walker2d
description:
code: []
env:
  id: Walker2d-v5
  kwargs: {}
  num_envs: 1
  vectorization: sync
  max_episode_steps:
  wrappers: []
metric:
  catalog: standard_rl
  params:
    gamma: 0.98
  components: {}
  aggregator:
  dim:
  set_size: 5
  concave: required
reward:
  dim:
  hidden_sizes:
  - 32
  - 32
  activation: relu
  learning_rate: 0.004
  gamma:
  updates: 64
  aggregator:
    family: polynomial
    degree: 2
  use_target: true
  target_rate: 0.1
  target_mix: 0.5
  diversity:
    weight: 0.0
    distance: l2
  decompose: learned
  fit_loss: sets
  rrd:
    subsequence: 32
    weight: 1.0
outer:
  batch_sets: 64
  extra_sets: 10
  candidates: 8
  candidate_data: fresh
  selection_budget:
  selection_reuse: false
  new_trajectories: 10
  replay_capacity: 64
  initial_trajectories: 64
  initial_steps:
  inner_iterations: 2
  rollout_trajectories: true
  candidate_episodes: false
agent:
  backend: ppo
  params:
    learning_rate: 0.0005
    critic_learning_rate: 0.0008
    hidden_sizes:
    - 64
    - 64
    num_steps: 2048
    update_epochs: 10
    minibatch_size: 64
    gamma: 0.98
    gae_lambda: 0.8
    clip_coef: 0.2
    ent_coef: 0.001
train:
  method: lr4gpm
  engineered_reward:
  total_steps: 1000000
  seed: 0
  eval_every: 20000
  eval_sets: 5
  checkpoint_every: 1
  out: runs
  torch_threads: 1
