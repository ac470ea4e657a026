# specs/iroko_learned.yaml with the hybrid reward of `reward.decompose: auto`: the same
# metric, log(throughput) − δ·log(delay), with throughput written as the mean of per-step
# rates, 8e-6 · mean(bytes_delivered / interval_s) — equal to the catalog's
# 8e-6 · sum(bytes_delivered) / (length() · interval_s) while the interval is fixed (Iroko's
# is) — so that it decomposes over the episode's fixed 100 steps (env.max_episode_steps):
# its per-step reward is exact, and r_ψ learns only the delay, a ratio of sums that does not
# decompose. `metricwrap check specs/iroko_hybrid.yaml` prints the split. Measured beside
# specs/iroko_learned.yaml in docs/RESULTS.md (Iroko, appendix).
name: iroko_hybrid
env:
  id: metricwrap/Iroko-v0
  kwargs:
    topology: fat_tree
    traffic: stag_prob_0_2_3
    interval_s: 0.1
    episode_s: 10.0          # 100 control steps (Iroko plays 60 s; shorter episodes let the
                             # optimistic update evaluate candidates on whole episodes cheaply)
  num_envs: 1
  max_episode_steps: 100     # = episode_s / interval_s: the length a mean() decomposes over
metric:
  components:                # the catalog's networking entry, throughput as a mean of rates
    throughput: "8e-6 * mean(info.bytes_delivered / info.interval_s)"   # Mbit/s
    delay: "1000 * sum(info.delay_bytes) / max(sum(info.bytes_delivered), 1)"   # ms per byte
  aggregator: "log(throughput) - delta * log(delay)"
  params: {delta: 1.0}
  set_size: 10               # n_η
reward:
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
    learning_rate: 0.0003        # l_a (the paper: 8e-5, at which no policy moves in 200k steps)
    critic_learning_rate: 0.0008 # l_c
    hidden_sizes: [128, 128]
    num_steps: 1024              # n_H
    update_epochs: 5
    minibatch_size: 64
    gamma: 0.999
    gae_lambda: 0.98
    clip_coef: 0.2
    ent_coef: 0.0001
    init_log_std: -1.6           # σ = 0.2 (the paper: 1): most hosts start near the low rates
    distribution: gaussian       # clipped to [0.001, 1] (the measured default for these bounds)
    rescale_actions: false       # clip N(μ, σ) to [0.001, 1]: starts at low rates (−0.5 on the
                                 # metric) rather than at half capacity (−1.1)
train:
  total_steps: 100000         # make run: 100k env steps (README quotes its wall time)
  eval_every: 10000
  eval_sets: 5                   # the protocol of docs/RESULTS.md: 5 sets of n_η
