# `make run`: the data-centre network (a fluid-level simulation of Iroko's fat-tree scenario,
# see metricwrap/envs/iroko): 16 hosts, each setting its own sending rate.
#
# The metric is the paper's log(throughput) − δ·log(delay), δ = 1, written so that every ν
# component decomposes into per-step terms (`metricwrap check specs/iroko.yaml` prints the
# split): throughput as the mean of per-step Mbit/s, the delay as the byte-weighted mean per-byte
# delay over the set, 10 · Σ delay_bytes / Σ bytes (ms). The catalog's form averages each
# episode's own delay instead; the two agree to 4 digits on a constant rate of 0.2 (1.6868) and
# on the trained policies (`metricwrap eval RUN --metric specs/iroko_hybrid.yaml`). With every
# component exact, `reward.decompose: auto` learns nothing and the run is PPO on the exact
# chain-rule gradient of ρ(J) (no random fill, no reward fit, no candidates).
#
# Each component is also a sum over hosts of per-host per-step terms (`agents(total, parts)` on
# the env's `per_host_info` fields: the same ν to the bit), so every host is an agent with its
# own exact reward (measured in docs/RESULTS.md, Iroko):
# - one actor shared by every host (`actor.shared`, parameter sharing across homogeneous
#   agents), reading its own block of `observation: hosts` — its rate and the largest backlog
#   and link loads on its flows' paths — so the policy is closed-loop: it backs off where its
#   own paths queue;
# - `per_agent`: host i gets its flows' share of bytes and byte-delay as its vector reward, its
#   own GAE under a centralised critic of 16 × 3 values, Â_i = ∇ρ(Ĵ) · A^GAE_i at the global
#   Ĵ, and its own ratio in the clipped surrogate (agents/ppo/per_agent.py) — MAPPO with
#   individual rewards, a biased gradient where hosts share queues;
# - it starts at 0.1 of capacity (`actor.init_action`): a clipped Gaussian started at the
#   lowest rate loses hosts whose every sample is clipped;
# - σ is scheduled 0.1 → 0.005 and the learning rates decay linearly to 0 over the run
#   (`log_std_anneal`, `lr_anneal`); updates are KL-bounded (`target_kl`), every 256 steps;
# - γ 0.95 and no bootstrap at the 100-interval time limit (ν is a per-episode sum).
# One scalar advantage for the 16-dimensional action instead (the spec before per-host credit):
# specs/iroko_shared.yaml; per-host credit at its σ schedule (0.1 → 0.03): specs/iroko_per_host.yaml.
# The paper's column: specs/iroko_paper.yaml. LR4GPM with r_ψ learning both components of the
# catalog's form: specs/iroko_learned.yaml.
name: iroko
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
    log_std_anneal: {end: -5.3, steps: 200000}  # ... to 0.005 at train.total_steps
    target_kl: 0.1
    per_agent: true              # host i: its own exact rewards, GAE and ratio
    lr_anneal: {end: 0.0, steps: 200000}        # both learning rates → 0 at train.total_steps
    actor:
      shared: true               # one network for every host, on that host's block
      init_action: 0.1           # every host starts at 0.1 of capacity (metric 1.10)
    bootstrap_timeouts: false    # the time limit ends the episode ν is summed over
train:
  total_steps: 200000        # make run: 200k env steps (README quotes its wall time)
  eval_every: 25000
  eval_sets: 5                   # the protocol of docs/RESULTS.md: 5 sets of n_η
