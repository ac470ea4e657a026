# specs/driving_paper.yaml with metricwrap's defaults and the hybrid reward of `reward.decompose: auto`:
# the same DAI-2020 score, with the distance written as a sum of per-step increments,
# 100 · sum(info.progress_delta / info.route_length) (in % of the route) — equal to 100 · the catalog's
# last(info.progress) / last(info.route_length), because the env's progress is the running sum
# of its progress_delta and route_length is fixed per env (tests/envs/test_driving.py)
# — so that it decomposes: its per-step reward is exact, as time = length() is (r_t = 1), and
# r_ψ learns only safe and lane (a product of indicators and a mean over episodes of varying
# length, which do not). `metricwrap check specs/driving_hybrid.yaml` prints the split.
# Selection uses metricwrap's defaults (candidates raced within 20 % of the steps, the winner's
# episodes reused, the random fill a share of the budget: docs/authoring-specs.md).
name: driving_hybrid
env:
  id: metricwrap/DrivingLoop-v0
  kwargs: {longitudinal: true, vehicles_count: 3, laps: 1}
  num_envs: 1
metric:
  components:                  # the catalog's driving entry, distance as a sum of increments
    safe: "last(info.lap_complete) * (1 - any(info.crashed)) * all(info.on_road)"
    time: "length()"
    lane: "mean(info.lane_offset) / last(info.half_road_width)"
    distance: "100 * sum(info.progress_delta / info.route_length)"   # % of the route, so that
                               # its per-step reward (~0.5) is on time's scale (1) for the critic
  aggregator: "alpha * safe * (1 - time / max_steps) + beta * (1 - lane) + gamma * distance / 100"
  params: {max_steps: 600, alpha: 0.4, beta: 0.1, gamma: 0.5}   # B_max: the env's time limit
  set_size: 5                  # n_η (the paper: 20; every candidate evaluation costs n_η episodes)
reward:
  decompose: auto              # time and distance exact, r_ψ learns safe and lane
  aggregator: {family: known_form}   # ρ̂ = ρ(a ⊙ y + b): the declared ρ, not a polynomial — over
                               # episodes time and distance are nearly collinear (distance ≈
                               # speed · time), and a fitted polynomial put their weights where
                               # crashing sooner paid: 0.33 → 0.12 in 100k steps (RESULTS)
  fit_loss: rrd                # each learned output pinned to its own ν component, episode by
                               # episode (randomized return decomposition), so that ρ reads it
  hidden_sizes: [256, 256]     # NET_r
  learning_rate: 0.0051        # l_r
  updates: 50                  # H
  diversity: {weight: 0.43, distance: l2}   # λ_RD
outer:
  batch_sets: 64               # n_B
  extra_sets: 20               # K
  candidates: 3                # m (the paper: 16; each candidate evaluation costs n_η episodes)
  candidate_data: rollout
  new_trajectories: 5          # n_E (the paper: 20; = n_η: the winner's evaluation episodes,
                               # and the training rollouts' episodes also go to 𝔅)
  replay_capacity: 2048        # n_𝔅
  inner_iterations: 2
agent:
  backend: ppo
  params:
    learning_rate: 0.0001          # l_a
    critic_learning_rate: 0.0003   # l_c
    hidden_sizes: [128, 128]
    num_steps: 2048                # n_H (the paper: 4096)
    update_epochs: 5
    minibatch_size: 128
    gamma: 0.99
    gae_lambda: 0.99
    clip_coef: 0.4
    ent_coef: 0.00001
train:
  total_steps: 300000
  eval_every: 15000
  eval_sets: 5                   # the protocol of docs/RESULTS.md: 5 sets of n_η
