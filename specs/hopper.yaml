# Hopper-v5, standard RL as a metric: ν = discounted return, ρ = identity.
# Hyperparameters: the paper's LR4GPM table (Hopper column).
name: hopper
env:
  id: Hopper-v5
  num_envs: 1
metric:
  catalog: standard_rl
  params: {gamma: 0.99}
  set_size: 5              # n_η
  concave: required        # ρ = identity is affine
reward:
  decompose: learned       # the paper's LR4GPM: r_ψ learns every component (under the
                           # default auto, ν = the discounted return is exact: nothing learned)
  hidden_sizes: [64, 64]   # NET_r
  learning_rate: 0.008     # l_r
  updates: 32              # H
outer:
  batch_sets: 32           # n_B
  extra_sets: 10           # K
  candidates: 8            # m
  new_trajectories: 10     # n_E
  replay_capacity: 64      # n_𝔅
  # Algorithm 1's selection and fill (metricwrap's defaults race the candidates
  # within 20 % of the steps and reuse the winner's episodes: docs/authoring-specs.md)
  candidate_data: fresh       # a fresh rollout per candidate
  selection_budget: null      # n_η fresh episodes per candidate, n_E of the winner
  selection_reuse: false
  candidate_episodes: false   # 𝔅 gets the kept policy's episodes only
  initial_trajectories: 64   # the random fill: n_𝔅 episodes
agent:
  backend: ppo
  params:
    learning_rate: 0.0008        # l_a
    critic_learning_rate: 0.001  # l_c
    hidden_sizes: [64, 64]
    num_steps: 2048              # n_H
    update_epochs: 10
    minibatch_size: 128
    gamma: 0.99
    gae_lambda: 0.95
    clip_coef: 0.2
    ent_coef: 0.001
train:
  total_steps: 1000000
  eval_every: 20000
  eval_sets: 5                   # the protocol of docs/RESULTS.md: 5 sets of n_η
