"""SB3 PPO, unchanged, learns from the wrapped env's learned reward and improves the true metric.

The metric is one the env's reward does not express: how fast the pendulum spins,
ν = mean_t |θ̇_t| (obs[2] is θ̇), ρ = identity. A random policy keeps |θ̇| ≈ 2.9 and the untrained
policy (torque ≈ 0) ≈ 2.6; pumping energy in (torque along θ̇) reaches the 8 rad/s cap.
"""

from __future__ import annotations

import gymnasium as gym
import pytest
import torch

from metricwrap import score_policy, wrap
from metricwrap.loader import load_spec_text

SPEC = """
env: {id: Pendulum-v1}
metric:
  components: {spin: "mean(abs(obs[2]))"}
  aggregator: "spin"
  set_size: 2
reward: {updates: 16}
outer: {batch_sets: 8, extra_sets: 4, replay_capacity: 64}
agent: {params: {gamma: 0.99}}
"""
BUDGET = 20_000  # env steps of PPO on the learned reward (about 20 s on 2 shared cores)
EPISODES = 10  # fresh evaluation episodes, seeds 1000 ... 1009


def train_and_score(seed: int) -> tuple[float, float, float, int]:
    """(random, untrained, trained) true metric and the number of refits, for one seed."""
    from stable_baselines3 import PPO

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        spec = load_spec_text(SPEC, "spin.yaml")
        env = wrap(gym.make("Pendulum-v1"), spec, refit_every=5, seed=seed)
        model = PPO("MlpPolicy", env, n_steps=1024, batch_size=64, gamma=0.99, seed=seed)
        space = gym.make("Pendulum-v1").action_space
        space.seed(seed)
        random_score = score_policy(spec, lambda obs: space.sample(), EPISODES)
        untrained = score_policy(
            spec, lambda obs: model.predict(obs, deterministic=True)[0], EPISODES
        )
        model.learn(BUDGET)
        trained = score_policy(
            spec, lambda obs: model.predict(obs, deterministic=True)[0], EPISODES
        )
    finally:
        torch.set_num_threads(threads)
    return random_score, untrained, trained, env.online.refits


@pytest.mark.slow
def test_sb3_ppo_on_the_learned_reward_improves_the_declared_metric():
    random_score, untrained, trained, refits = train_and_score(seed=0)
    assert refits >= 15  # 100 episodes of 200 steps, a refit every 5
    assert 2.0 < random_score < 3.2 and untrained < 3.2
    assert trained > random_score + 0.75, (random_score, untrained, trained)


@pytest.mark.slow
@pytest.mark.parametrize(
    "script, args",
    [("sb3_ppo.py", ["--steps", "1024"]), ("cleanrl_loop.py", ["--total-steps", "2048"])],
)
def test_documented_examples_run(script, args, tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / script
    extra = ["--out", str(tmp_path / "run")] if script == "sb3_ppo.py" else []
    done = subprocess.run(
        [sys.executable, str(path), *args, *extra],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "metric" in done.stdout


CALLBACK_SPEC = """
env: {id: CartPole-v1}
metric:
  components: {ret: "sum(reward)", tilt: "max(abs(obs[2]))"}
  aggregator: "ret - 10 * tilt"
  set_size: 2
reward: {updates: 2}
outer: {batch_sets: 2, extra_sets: 1, replay_capacity: 16}
"""


def test_the_callback_logs_the_true_metric_and_the_refit_statistics(tmp_path):
    pytest.importorskip("stable_baselines3", reason="needs stable-baselines3 (the test extra)")
    import csv

    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure

    from metricwrap.sb3 import MetricCallback

    spec = load_spec_text(CALLBACK_SPEC, "cb.yaml")  # every refit point fits: 256 steps
    env = wrap(gym.make("CartPole-v1"), spec, refit_every=2, refit_budget=None)
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(256, callback=MetricCallback())
    with open(tmp_path / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    keys = set(rows[-1])
    assert {"metric/rho", "metric/nu/ret", "metric/nu/tilt", "metric/refits"} <= keys
    assert {"reward/fit", "reward/heldout"} <= keys  # the fit's own statistics, as it names them
    last = rows[-1]
    assert float(last["metric/refits"]) == env.online.refits >= 1
    n = env.online.window  # the running ρ is the wrapper's over its n_η·k latest episodes
    assert float(last["metric/rho"]) == pytest.approx(
        env.online.metric.score(env.online.recent_nus(n)), rel=1e-6
    )


def test_import_metricwrap_imports_no_sb3():
    import subprocess
    import sys

    code = "import metricwrap, sys; print('stable_baselines3' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "False", done.stderr
