name: iroko
description:
env:
  id: metricwrap/Iroko-v0
  kwargs:
    topology: fat_tree
    traffic: stag_prob_0_2_3
    interval_s: 0.1
    episode_s: 10.0
    action_mode: log
  num_envs: 1
  vectorization: sync
  max_episode_steps:
metric:
  catalog: networking
  params:
    delta: 1.0
  components: {}
  aggregator:
  dim:
  set_size: 10
  concave: report
reward:
  dim:
  hidden_sizes:
  - 64
  - 64
  activation: relu
  learning_rate: 0.003
  gamma:
  updates: 32
  aggregator:
    family: polynomial
    degree: 2
  use_target: true
  target_rate: 0.1
  target_mix: 0.5
  diversity:
    weight: 0.2
    distance: l2
outer:
  batch_sets: 32
  extra_sets: 10
  candidates: 4
  candidate_data: rollout
  new_trajectories: 10
  replay_capacity: 1024
  initial_trajectories: 64
  inner_iterations: 4
  rollout_trajectories: true
agent:
  backend: ppo
  params:
    learning_rate: 0.0003
    critic_learning_rate: 0.0008
    hidden_sizes:
    - 128
    - 128
    num_steps: 1024
    update_epochs: 5
    minibatch_size: 64
    gamma: 0.999
    gae_lambda: 0.98
    clip_coef: 0.2
    ent_coef: 0.0001
    rescale_actions: false
    init_log_std: -0.5
train:
  method: lr4gpm
  engineered_reward:
  total_steps: 100000
  seed: 0
  eval_every: 20000
  eval_sets: 5
  checkpoint_every: 1
  out: runs
  torch_threads: 1
