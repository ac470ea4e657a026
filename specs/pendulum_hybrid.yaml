# Pendulum-v1 swung up and held high on little torque, aggregated by a generalised Gini welfare
# (worse-off objective first): one exact and one learned component, the wrapper example's spec
# (README, docs/wrappers.md, bench/wrapper_example.py).
name: pendulum_hybrid
env:
  id: Pendulum-v1
  num_envs: 4
  max_episode_steps: 200   # Pendulum never terminates: every episode lasts exactly 200 steps
metric:
  params: {weights: [0.7, 0.3]}
  components:
    height: "mean((1 + obs[0]) / 2)"               # mean height of the tip, 0 (down) to 1 (up)
    frugal: "1 - sqrt(mean(square(action[0]))) / 2" # 1 − RMS torque / max torque
  aggregator: "ggf(x, weights)"
  set_size: 10
  concave: required
# reward.decompose is auto (the default): height, a mean over the fixed 200 steps, gets its exact
# reward r_t = (1 + cos θ_t) / 400; r_ψ learns frugal (its constant term and the square root of a
# mean have no per-step form)
reward:
  gamma: 0.99              # γ of the learned returns: an episode-long ν needs the whole episode
  learning_rate: 0.001
  updates: 64
  aggregator: {family: known_form}   # ρ̂ = the declared ρ of (a ⊙ y + b)
  fit_loss: rrd                      # R_ψ pinned to frugal's own ν, episode by episode
agent:
  params:                  # rl-zoo's PPO settings for Pendulum, as the SB3 arm uses them
    gamma: 0.9
    learning_rate: 0.001
    critic_learning_rate: 0.001
    num_steps: 256         # × 4 envs: 1,024 steps per update
    update_epochs: 10
    minibatch_size: 64
    ent_coef: 0.0
train:
  total_steps: 60000
