# specs/iroko_learned.yaml with every ν component exact under `reward.decompose: auto`:
# the networking metric log(throughput) − δ·log(delay) with the delay written as the
# byte-weighted mean over the whole set of episodes, 10 · Σ delay_bytes / Σ bytes (ms, with
# delay_bytes in units of 10⁻⁴ byte·s and bytes in MB) — a ratio of two sums, each of which
# decomposes — instead of the catalog's mean over episodes of each episode's ratio (which does
# not). The two agree wherever the episodes of a set carry similar bytes; compare runs on the
# catalog's form with `metricwrap eval RUN --metric specs/iroko_hybrid.yaml`. Nothing is
# learned: with `outer.candidates: 0` this is PPO with a 3-output critic and the chain-rule
# advantage ∇ρ(Ĵ)·A^GAE, the exact policy gradient of ρ(J). The components are scaled so that
# their per-step rewards are of the same order (~0.1): the critic regresses all three with one
# summed loss. Measured in docs/RESULTS.md (Iroko, appendix).
name: iroko_exact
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
  components:
    throughput: "8e-6 * mean(info.bytes_delivered / info.interval_s)"   # Mbit/s
    delay_bytes: "1e-4 * sum(info.delay_bytes)"   # byte·s, in units of 10 kB·s
    bytes: "1e-6 * sum(info.bytes_delivered)"   # MB
  aggregator: "log(throughput) - delta * log(10 * delay_bytes / max(bytes, 1e-6))"
  params: {delta: 1.0}
  set_size: 10               # n_η
outer:
  candidates: 0              # no candidate selection: nothing learned, PPO on the exact gradient
  inner_iterations: 4        # PPO updates per outer iteration (logging granularity)
  selection_budget: null     # with no candidates, no selection episodes either
  selection_reuse: false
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
