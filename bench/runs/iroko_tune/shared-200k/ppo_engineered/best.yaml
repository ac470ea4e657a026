# best of 6 trials of /work/main/bench/runs/iroko_tune/shared-200k/ppo_engineered/optuna.db: trial 5, objective 2.06501
# set by metricwrap tune: train.method='ppo', train.total_steps=200000, train.eval_every=25000, env.kwargs.omega=1.0, agent.params.learning_rate=0.0003750745574291497, agent.params.init_log_std=-2.794579995131866, agent.params.target_kl=0.05, agent.params.gamma=0.9
name: iroko
env:
  id: metricwrap/Iroko-v0
  kwargs:
    topology: fat_tree
    traffic: stag_prob_0_2_3
    interval_s: 0.1
    episode_s: 10.0          # 100 control steps
    observation: hosts       # per host: its rate, then its paths' largest backlog, bw_rx, bw_tx
    omega: 1.0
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
  selection_budget:          # with no candidates, no selection episodes either
  selection_reuse: false
agent:
  backend: ppo
  params:
    learning_rate: 0.0003750745574291497
    critic_learning_rate: 0.0008
    hidden_sizes: [128, 128]
    num_steps: 256
    update_epochs: 5
    minibatch_size: 64
    gamma: 0.9
    gae_lambda: 0.9
    clip_coef: 0.2
    ent_coef: 0.0001
    distribution: gaussian       # clipped to [0.001, 1]
    rescale_actions: false
    init_action: 0.1             # every host starts at 0.1 of capacity (metric 1.10)
    init_log_std: -2.794579995131866 # σ = 0.1 ...
    final_log_std: -3.5          # ... to 0.03 over the first 150k trained transitions
    log_std_steps: 150000
    target_kl: 0.05
    lr_anneal_steps: 200000      # both learning rates → 0 at train.total_steps
    shared_actor: true           # one network for every host, on that host's block
    bootstrap_timeouts: false    # the time limit ends the episode ν is summed over
train:
  total_steps: 200000        # make run: 200k env steps (README quotes its wall time)
  eval_every: 25000
  method: ppo
