name: iroko
description:
code: []
env:
  id: metricwrap/Iroko-v0
  kwargs:
    topology: fat_tree
    traffic: stag_prob_0_2_3
    interval_s: 0.1
    episode_s: 10.0
    observation: hosts
    omega: 1.0
  num_envs: 1
  vectorization: sync
  max_episode_steps: 100
  wrappers: []
metric:
  catalog:
  params:
    delta: 1.0
  components:
    bytes: 1e-6 * sum(info.bytes_delivered)
    delay_bytes: 1e-4 * sum(info.delay_bytes)
    throughput: 8e-6 * mean(info.bytes_delivered / info.interval_s)
  aggregator: log(throughput) - delta * log(10 * delay_bytes / max(bytes, 1e-6))
  dim:
  set_size: 10
  concave: report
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
  batch_sets: 32
  extra_sets: 10
  candidates: 0
  candidate_data: rollout
  selection_budget:
  selection_reuse: false
  new_trajectories: 10
  replay_capacity: 64
  initial_trajectories:
  initial_steps:
  inner_iterations: 4
  rollout_trajectories: true
  candidate_episodes: true
agent:
  backend: ppo
  params:
    learning_rate: 0.0003750745574291497
    critic_learning_rate: 0.0008
    hidden_sizes:
    - 128
    - 128
    num_steps: 256
    update_epochs: 5
    minibatch_size: 64
    gamma: 0.9
    gae_lambda: 0.9
    clip_coef: 0.2
    ent_coef: 0.0001
    distribution: gaussian
    rescale_actions: false
    init_action: 0.1
    init_log_std: -2.794579995131866
    final_log_std: -3.5
    log_std_steps: 150000
    target_kl: 0.05
    lr_anneal_steps: 200000
    shared_actor: true
    bootstrap_timeouts: false
train:
  method: ppo
  engineered_reward:
  total_steps: 200000
  seed: 3
  eval_every: 25000
  eval_sets: 5
  checkpoint_every: 1
  out: runs
  torch_threads: 1
