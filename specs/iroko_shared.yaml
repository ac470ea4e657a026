# `make run`'s spec before per-host credit (make run is specs/iroko.yaml): the data-centre
# network (a fluid-level simulation of Iroko's fat-tree scenario, see metricwrap/envs/iroko), a
# central controller setting each of the 16 hosts' sending rates, one scalar advantage per step
# for the 16-dimensional action. The base of the fair searches of docs/RESULTS.md (Iroko).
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
# The policy (measured in docs/RESULTS.md, Iroko):
# - one actor shared by every host (`actor.shared`, parameter sharing across homogeneous
#   agents), reading its own block of `observation: hosts` — its rate and the largest backlog
#   and link loads on its flows' paths — so each host's gradient is averaged over all 16 and
#   the policy is closed-loop: it backs off where its own paths queue;
# - it starts at 0.1 of capacity (`actor.init_action`): a clipped Gaussian started at the
#   lowest rate loses hosts whose every sample is clipped;
# - σ is scheduled 0.1 → 0.03, the learning rates decay linearly to 0 over the run
#   (`lr_anneal`), updates are KL-bounded (`target_kl`), every 256 steps;
# - γ 0.95 and no bootstrap at the 100-interval time limit (ν is a per-episode sum).
# The paper's column: specs/iroko_paper.yaml. LR4GPM with r_ψ learning both components of the
# catalog's form: specs/iroko_learned.yaml. It scores below this spec, and so does an
# open-loop policy (Iroko's port view, one output per host, `actor.state_lr_scale: 0`, 300k steps).
name: iroko_shared
env:
  id: metricwrap/Iroko-v0
  kwargs:
    topology: fat_tree
    traffic: stag_prob_0_2_3
    interval_s: 0.1
    episode_s: 10.0          # 100 control steps
    observation: hosts       # per host: its rate, then its paths' largest backlog, bw_rx, bw_tx
  num_envs: 1
  max_episode_steps: 100     # = episode_s / interval_s: the length a mean() decomposes over
metric:
  components:                # (this order is the critic's output order, as the runs had it)
    bytes: "1e-6 * sum(info.bytes_delivered)"   # MB
    delay_bytes: "1e-4 * sum(info.delay_bytes)"   # byte·s, in units of 10 kB·s
    throughput: "8e-6 * mean(info.bytes_delivered / info.interval_s)"   # Mbit/s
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
    lr_anneal: {end: 0.0, steps: 200000}        # both learning rates → 0 at train.total_steps
    actor:
      shared: true               # one network for every host, on that host's block
      init_action: 0.1           # every host starts at 0.1 of capacity (metric 1.10)
    bootstrap_timeouts: false    # the time limit ends the episode ν is summed over
train:
  total_steps: 200000        # make run's budget: 200k env steps
  eval_every: 25000
  eval_sets: 5                   # the protocol of docs/RESULTS.md: 5 sets of n_η
