# best of 6 trials of /work/main/bench/runs/iroko_tune/shared-200k/lr4gpm/optuna.db: trial 1, objective 1.97133
# set by metricwrap tune: metric.components={'throughput': '8e-6 * mean(info.bytes_delivered / info.interval_s)', 'delay': '1000 * sum(info.delay_bytes) / max(sum(info.bytes_delivered), 1)'}, metric.aggregator='log(throughput) - delta * log(delay)', outer.candidates=8, outer.selection_budget=0.2, outer.selection_reuse=True, reward.aggregator.family='known_form', reward.fit_loss='rrd', train.total_steps=200000, train.eval_every=25000, agent.params.learning_rate=0.0002612293709960431, agent.params.init_log_std=-1.9915457091809787, agent.params.target_kl=0.05, agent.params.gamma=0.99
name: iroko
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
    throughput: 8e-6 * mean(info.bytes_delivered / info.interval_s)
    delay: 1000 * sum(info.delay_bytes) / max(sum(info.bytes_delivered), 1)
  aggregator: "log(throughput) - delta * log(delay)"
  params: {delta: 1.0}
  set_size: 10               # n_η
outer:
  candidates: 8              # nothing is learned, so nothing to select between
  inner_iterations: 4        # PPO updates per outer iteration (logging granularity)
  selection_budget: 0.2      # with no candidates, no selection episodes either
  selection_reuse: true
agent:
  backend: ppo
  params:
    learning_rate: 0.0002612293709960431
    critic_learning_rate: 0.0008
    hidden_sizes: [128, 128]
    num_steps: 256
    update_epochs: 5
    minibatch_size: 64
    gamma: 0.99
    gae_lambda: 0.9
    clip_coef: 0.2
    ent_coef: 0.0001
    distribution: gaussian       # clipped to [0.001, 1]
    rescale_actions: false
    init_action: 0.1             # every host starts at 0.1 of capacity (metric 1.10)
    init_log_std: -1.9915457091809787 # σ = 0.1 ...
    final_log_std: -3.5          # ... to 0.03 over the first 150k trained transitions
    log_std_steps: 150000
    target_kl: 0.05
    lr_anneal_steps: 200000      # both learning rates → 0 at train.total_steps
    shared_actor: true           # one network for every host, on that host's block
    bootstrap_timeouts: false    # the time limit ends the episode ν is summed over
train:
  total_steps: 200000        # make run: 200k env steps (README quotes its wall time)
  eval_every: 25000
reward:
  aggregator:
    family: known_form
  fit_loss: rrd
