# The data-centre network (a fluid-level simulation of Iroko's fat-tree scenario, see
# metricwrap/envs/iroko): a central controller sets each of the 16 hosts' sending rates.
# The metric is the paper's log(throughput) − δ·log(delay), δ = 1 (throughput in Mbit/s over
# the delivery time, delay the mean per-byte delay in ms), from the catalog's networking entry.
# Hyperparameters: the paper's LR4GPM table (Iroko column), except where noted; Iroko's own
# action (absolute per-host rates). The paper-faithful spec of docs/RESULTS.md's Iroko rows
# (there run as specs/iroko.yaml); specs/iroko.yaml is now the tuned one `make run` trains.
name: iroko
env:
  id: metricwrap/Iroko-v0
  kwargs:
    topology: fat_tree
    traffic: stag_prob_0_2_3
    interval_s: 0.1
    episode_s: 10.0          # 100 control steps (Iroko plays 60 s; shorter episodes let the
                             # optimistic update evaluate candidates on whole episodes cheaply)
  num_envs: 1
metric:
  catalog: networking
  params: {delta: 1.0}
  set_size: 10               # n_η
reward:
  decompose: learned       # the paper's LR4GPM (no Iroko component decomposes: auto would learn every one too)
  hidden_sizes: [64, 64]     # NET_r
  learning_rate: 0.003       # l_r
  updates: 32                # H
  diversity: {weight: 0.2, distance: l2}   # λ_RD
outer:
  batch_sets: 32             # n_B
  extra_sets: 10             # K
  candidates: 4              # m (the paper: 16; every candidate evaluation costs n_η episodes)
  candidate_data: rollout
  new_trajectories: 10       # n_E
  replay_capacity: 1024      # n_𝔅
  initial_trajectories: 64
  inner_iterations: 4
  # the selection these results ran with (metricwrap's defaults race the candidates
  # within 20 % of the steps and reuse the winner's episodes: docs/authoring-specs.md)
  selection_budget: null      # n_η fresh episodes per candidate, n_E of the winner
  selection_reuse: false
  candidate_episodes: false
agent:
  backend: ppo
  params:
    learning_rate: 0.00008       # l_a
    critic_learning_rate: 0.0008 # l_c
    hidden_sizes: [128, 128]
    num_steps: 1024              # n_H
    update_epochs: 5
    minibatch_size: 64
    gamma: 0.999
    gae_lambda: 0.98
    clip_coef: 0.2
    ent_coef: 0.0001
    rescale_actions: false       # clip N(μ, σ) to [0.001, 1]: starts at low rates (−0.5 on the
                                 # metric) rather than at half capacity (−1.1)
train:
  total_steps: 200000
  eval_every: 10000
  eval_sets: 5                   # the protocol of docs/RESULTS.md: 5 sets of n_η
