# Reacher-v5, standard RL as a metric: ν = discounted return, ρ = identity.
# Hyperparameters: the paper's LR4GPM table (Reacher column), except the reward-learning and
# outer-loop settings marked "tuned", chosen with every env step counted: the reward fit needs more gradient steps than the
# paper's H, and fresh candidate rollouts cost 4× the training steps (docs/RESULTS.md, MuJoCo).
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
  decompose: learned       # the paper's LR4GPM: r_ψ learns every component (under the
                           # default auto, ν = the discounted return is exact: nothing learned)
  hidden_sizes: [64, 64]   # NET_r
  learning_rate: 0.003     # l_r (tuned; the paper: 0.008)
  updates: 200             # H (tuned; the paper: 32)
  aggregator: {family: known_form}   # ρ is the identity: ρ̂(y) = a·y + b (tuned)
outer:
  batch_sets: 32           # n_B (tuned; the paper: 16)
  extra_sets: 5            # K
  candidates: 4            # m (tuned; the paper: 8)
  candidate_data: rollout  # tuned: candidates update on half-windows of the last rollout
  new_trajectories: 10     # n_E
  replay_capacity: 256     # n_𝔅 (tuned; the paper: 64)
  initial_trajectories: 64
  inner_iterations: 4      # tuned
  # the selection these results ran with (metricwrap's defaults race the candidates
  # within 20 % of the steps and reuse the winner's episodes: docs/authoring-specs.md)
  selection_budget: null      # n_η fresh episodes per candidate, n_E of the winner
  selection_reuse: false
  candidate_episodes: false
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
  eval_every: 10000
  eval_sets: 5                   # the protocol of docs/RESULTS.md: 5 sets of n_η
