# A tiny, fast spec for CI and for trying sweeps: CartPole-v1, PPO on the env's own reward,
# ν = discounted return, ρ = identity. A run is a few thousand env steps (a few seconds on one
# core); it proves plumbing, not learning.
name: tiny
env:
  id: CartPole-v1
  num_envs: 1
  max_episode_steps: 100
metric:
  catalog: standard_rl
  params: {gamma: 0.99}
  set_size: 2
agent:
  backend: ppo
  params:
    learning_rate: 0.0003
    critic_learning_rate: 0.001
    hidden_sizes: [16]
    activation: tanh
    clip_coef: 0.2
    num_steps: 256
    update_epochs: 2
    minibatch_size: 64
train:
  method: ppo
  total_steps: 1024
  eval_every: 512
  eval_sets: 1
  torch_threads: 1
