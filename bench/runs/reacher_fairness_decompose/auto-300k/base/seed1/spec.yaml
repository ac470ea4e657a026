name: reacher_fairness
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
  catalog:
  params:
    gamma: 0.99
    weights:
    - 0.7
    - 0.3
  components:
    distance: discounted_sum(info.reward_dist, gamma)
    control: discounted_sum(info.reward_ctrl, gamma)
  aggregator: ggf(x, weights)
  dim:
  set_size: 5
  concave: required
reward:
  dim:
  hidden_sizes:
  - 64
  - 64
  activation: relu
  learning_rate: 0.008
  gamma:
  updates: 32
  aggregator:
    family: polynomial
    degree: 2
  use_target: true
  target_rate: 0.1
  target_mix: 0.5
  diversity:
    weight: 0.0
    distance: l2
  decompose: auto
  fit_loss: sets
  rrd:
    subsequence: 32
    weight: 1.0
outer:
  batch_sets: 16
  extra_sets: 5
  candidates: 8
  candidate_data: rollout
  selection_budget: 0.2
  selection_reuse: true
  new_trajectories: 10
  replay_capacity: 64
  initial_trajectories:
  initial_steps:
  inner_iterations: 2
  rollout_trajectories: true
  candidate_episodes: true
agent:
  backend: ppo
  params:
    num_steps: 1024
    minibatch_size: 32
    gae_lambda: 0.98
    clip_coef: 0.1
    ent_coef: 0.0001
train:
  method: lr4gpm
  engineered_reward:
  total_steps: 300000
  seed: 1
  eval_every: 10000
  eval_sets: 5
  checkpoint_every: 1
  out: runs
  torch_threads: 1
