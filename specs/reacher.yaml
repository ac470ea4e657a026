# Reacher-v5, standard RL as a metric: ν = discounted return, ρ = identity.
# Hyperparameters: the paper's LR4GPM table (Reacher column).
name: reacher
env:
  id: Reacher-v5
  num_envs: 1
metric:
  catalog: standard_rl
  params: {gamma: 0.99}
  set_size: 5              # n_η
  concave: required        # ρ = identity is affine
reward:
  hidden_sizes: [64, 64]   # NET_r
  learning_rate: 0.008     # l_r
  updates: 32              # H
outer:
  batch_sets: 16           # n_B
  extra_sets: 5            # K
  candidates: 8            # m
  new_trajectories: 10     # n_E
  replay_capacity: 64      # n_𝔅
agent:
  backend: ppo
  params:
    learning_rate: 0.0008        # l_a
    critic_learning_rate: 0.001  # l_c
    hidden_sizes: [64, 64]
    num_steps: 1024              # n_H
    update_epochs: 10
    minibatch_size: 32
    gamma: 0.99
    gae_lambda: 0.98
    clip_coef: 0.1
    ent_coef: 0.0001
train:
  total_steps: 1000000
  eval_every: 20000
