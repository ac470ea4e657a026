name: reacher
description:
code: []
env:
  id: Reacher-v5
  kwargs: {}
  num_envs: 1
  vectorization: sync
  max_episode_steps:
  wrappers: []
metric:
  catalog: standard_rl
  params:
    gamma: 0.99
  components: {}
  aggregator:
  dim:
  set_size: 5
  concave: required
reward:
  dim:
  hidden_sizes:
  - 64
  - 64
  activation: relu
  learning_rate: 0.003
  gamma:
  updates: 200
  aggregator:
    family: known_form
  use_target: true
  target_rate: 0.1
  target_mix: 0.5
  diversity:
    weight: 0.0
    distance: l2
  decompose: learned
  fit_loss: rrd
  rrd:
    subsequence: 32
    weight: 1.0
outer:
  batch_sets: 32
  extra_sets: 5
  candidates: 4
  candidate_data: rollout
  selection_budget: 0.2
  selection_reuse: true
  new_trajectories: 10
  replay_capacity: 256
  initial_trajectories:
  initial_steps:
  inner_iterations: 4
  rollout_trajectories: true
  candidate_episodes: true
agent:
  backend: ppo
  params:
    learning_rate: 0.0008
    critic_learning_rate: 0.001
    hidden_sizes:
    - 64
    - 64
    num_steps: 1024
    update_epochs: 10
    minibatch_size: 32
    gamma: 0.99
    gae_lambda: 0.98
    clip_coef: 0.1
    ent_coef: 0.0001
train:
  method: lr4gpm
  engineered_reward:
  total_steps: 300000
  seed: 2
  eval_every: 10000
  eval_sets: 5
  checkpoint_every: 1
  out: runs
  torch_threads: 1
