# Hopper-v5, standard RL as a metric (ν = discounted return, ρ = identity), with rsl-rl's PPO
# as the inner loop: specs/hopper.yaml with agent.backend: rsl_rl and the same PPO settings
# under rsl-rl's names (one optimiser for actor and critic, at the actor's rate l_a).
name: hopper_rsl_rl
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
  backend: rsl_rl
  params:
    learning_rate: 0.0008          # l_a
    actor_hidden_dims: [64, 64]
    critic_hidden_dims: [64, 64]
    activation: tanh
    num_steps_per_env: 2048        # n_H
    num_learning_epochs: 10
    num_mini_batches: 16           # 2048 / 16 = 128 per minibatch
    gamma: 0.99
    lam: 0.95
    clip_param: 0.2
    entropy_coef: 0.001
    value_loss_coef: 0.5
    max_grad_norm: 0.5
    schedule: fixed
    obs_normalization: true
    init_noise_std: 1.0
train:
  total_steps: 1000000
  eval_every: 20000
  eval_sets: 5                   # the protocol of docs/RESULTS.md: 5 sets of n_η
