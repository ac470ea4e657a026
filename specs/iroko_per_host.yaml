# specs/iroko_shared.yaml with per-agent credit for its shared actor: every host is an agent
# with its own exact reward. Each ν component is written as a sum over hosts of per-host
# per-step terms (`agents(total, parts)`, the env's per-host info fields from `per_host_info`),
# the same numbers as specs/iroko_shared.yaml's; `agent.params.per_agent` then gives host i its
# own share of each component as its vector reward, its own GAE under a centralised critic of
# 16 × 3 outputs, Â_i = ∇ρ(Ĵ) · A^GAE_i at the global Ĵ, and its own ratio in the surrogate
# (agents/ppo/per_agent.py). Everything else is specs/iroko_shared.yaml's. Measured against it
# in bench/results/iroko_per_host.md; make run (specs/iroko.yaml) is this spec with σ annealed
# to 0.005 over the whole run.
name: iroko_per_host
env:
  id: metricwrap/Iroko-v0
  kwargs:
    topology: fat_tree
    traffic: stag_prob_0_2_3
    interval_s: 0.1
    episode_s: 10.0          # 100 control steps
    observation: hosts       # per host: its rate, then its paths' largest backlog, bw_rx, bw_tx
    per_host_info: true      # info.bytes_delivered_per_host, info.delay_bytes_per_host: (16,)
  num_envs: 1
  max_episode_steps: 100     # = episode_s / interval_s: the length a mean() decomposes over
metric:
  components:                # (this order is the critic's output order, as the runs had it)
    # agents(total, parts): the total, split over the hosts as parts (the host's own flows)
    bytes: "1e-6 * sum(agents(info.bytes_delivered, info.bytes_delivered_per_host))"   # MB
    delay_bytes: "1e-4 * sum(agents(info.delay_bytes, info.delay_bytes_per_host))"   # 10 kB·s
    throughput: "8e-6 * mean(agents(info.bytes_delivered, info.bytes_delivered_per_host) / info.interval_s)"
  aggregator: "log(throughput) - delta * log(10 * delay_bytes / max(bytes, 1e-6))"
  params: {delta: 1.0}
  set_size: 10               # n_η
outer:
  candidates: 0              # nothing is learned, so nothing to select between
  inner_iterations: 4        # PPO updates per outer iteration (logging granularity)
  selection_budget: null     # with no candidates, no selection episodes either
  selection_reuse: false
agent:
  backend: ppo
  params:
    learning_rate: 0.0003
    critic_learning_rate: 0.0008
    hidden_sizes: [128, 128]
    num_steps: 256
    update_epochs: 5
    minibatch_size: 64
    gamma: 0.95
    gae_lambda: 0.9
    clip_coef: 0.2
    ent_coef: 0.0001
    distribution: gaussian       # clipped to [0.001, 1]
    rescale_actions: false
    init_log_std: -2.3           # σ = 0.1 ...
    log_std_anneal: {end: -3.5, steps: 150000}  # ... to 0.03 over the first 150k trained steps
    target_kl: 0.1
    per_agent: true              # host i: its own exact rewards, GAE and ratio
    lr_anneal: {end: 0.0, steps: 200000}        # both learning rates → 0 at train.total_steps
    actor:
      shared: true               # one network for every host, on that host's block
      init_action: 0.1           # every host starts at 0.1 of capacity (metric 1.10)
    bootstrap_timeouts: false    # the time limit ends the episode ν is summed over
train:
  total_steps: 200000        # make run's budget: 200k env steps
  eval_every: 25000
  eval_sets: 5                   # the protocol of docs/RESULTS.md: 5 sets of n_η
