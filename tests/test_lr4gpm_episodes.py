"""Which episodes LR4GPM's outer loop puts in 𝔅 — counted exactly on fixed-length episodes."""

from __future__ import annotations

import csv

import pytest

from metricwrap.loader import load_spec_text
from metricwrap.train import train

SPEC = """\
env: {id: Pendulum-v1, max_episode_steps: 20}   # every episode lasts exactly 20 steps
metric: {catalog: standard_rl, set_size: 2}
reward: {hidden_sizes: [8], updates: 2, decompose: learned}  # the learned path under test
outer: {batch_sets: 2, extra_sets: 1, candidates: 3, new_trajectories: 3,
        replay_capacity: 64, initial_trajectories: 4, inner_iterations: 1,
        candidate_data: fresh, selection_budget: null, selection_reuse: false}
agent: {params: {num_steps: 40, hidden_sizes: [8], update_epochs: 1, minibatch_size: 40}}
train: {total_steps: 10000, eval_every: 100000, eval_sets: 1}
"""


@pytest.mark.parametrize(
    ("candidate_episodes", "added"),
    [
        # the training rollout's 2 episodes + n_E = 3 of the kept policy (its 2 evaluation
        # episodes and 1 more)
        (False, 2 + 3),
        # + 3 fresh candidate rollouts of 2 episodes each + the 2 candidates not kept × n_η = 2
        (True, 2 + 3 + 3 * 2 + 2 * 2),
    ],
)
def test_every_episode_reaches_the_buffer_when_asked(tmp_path, candidate_episodes, added):
    spec = load_spec_text(
        SPEC,
        overrides={"outer.candidate_episodes": candidate_episodes, "train.total_steps": 600},
    )
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    with open(result.run_dir / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    full = [r for r in rows[1:] if r["candidates/skipped"] != "1.0"]
    assert full and all(float(r["buffer/added"]) == added for r in full)
    # the steps those episodes cost are all counted: 3 × 40 candidate-rollout steps and
    # (3 × n_η + 1) × 20 selection steps per full iteration
    assert int(rows[-1]["steps/candidate"]) == 3 * 40 * len(full)
    assert int(rows[-1]["steps/select"]) == (3 * 2 + 1) * 20 * len(full)


def test_the_random_fill_sized_in_env_steps(tmp_path):
    spec = load_spec_text(SPEC, overrides={"outer.initial_steps": 50, "train.total_steps": 200})
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    with open(result.run_dir / "metrics.csv") as fh:
        first = next(csv.DictReader(fh))
    assert first["steps/random"] == "60"  # whole 20-step episodes until ≥ 50 steps: 3 of them
    from metricwrap.budget import estimate
    from metricwrap.loader import resolve

    assert estimate(resolve(spec), 20).random_fill == 50
