name: reacher
description:
env:
  id: Reacher-v5
  kwargs: {}
  num_envs: 1
  vectorization: sync
  max_episode_steps:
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
  updates: 200
  aggregator:
    family: polynomial
    degree: 2
  use_target: true
  target_rate: 0.1
  target_mix: 0.5
  diversity:
    weight: 0.0
    distance: l2
outer:
  batch_sets: 32
  extra_sets: 5
  candidates: 4
  candidate_data: rollout
  new_trajectories: 10
  replay_capacity: 256
  initial_trajectories: 64
  inner_iterations: 4
  rollout_trajectories: true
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
    advantage: paper
train:
  method: lr4gpm
  engineered_reward:
  total_steps: 200000
  seed: 1
  eval_every: 10000
  eval_sets: 5
  checkpoint_every: 1
  out: runs
  torch_threads: 1
