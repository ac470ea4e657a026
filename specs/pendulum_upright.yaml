# The worked example of docs/authoring-specs.md: time near upright and torque frugality on
# Pendulum-v1, aggregated by a generalised Gini welfare (worse-off objective first).
name: pendulum_upright
env:
  id: Pendulum-v1
  num_envs: 4
  max_episode_steps: 200   # Pendulum never terminates: every episode lasts exactly 200 steps
metric:
  params: {weights: [0.7, 0.3]}
  components:
    upright: "mean(obs[0] > 0.9)"          # fraction of steps with cos θ > 0.9
    frugal: "1 - mean(abs(action[0])) / 2"  # 1 = no torque at all
  aggregator: "ggf(x, weights)"             # generalised Gini welfare, worse-off first
  set_size: 10
  concave: required
# reward.decompose is auto (the default): both components are means over Pendulum's fixed 200
# steps, so both get exact rewards — upright r_t = (obs[0] > 0.9) / 200, frugal
# r_t = −|action[0]| / 400 with the constant 1 as its offset — and nothing is learned
train:
  total_steps: 200000
