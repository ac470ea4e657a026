"""Budgets that hold and show: one outer iteration by phase, the random fill, and a run that
never exceeds train.total_steps by more than one rollout."""

from __future__ import annotations

import csv

import pytest

from metricwrap.budget import estimate
from metricwrap.loader import load_plan_text, load_spec_text, resolve
from metricwrap.train import train

SPEC = """\
env: {id: CartPole-v1, max_episode_steps: 40}
metric: {catalog: standard_rl, set_size: 2}
reward: {hidden_sizes: [8], updates: 2, decompose: learned}  # the learned path under test
outer: {batch_sets: 2, extra_sets: 1, candidates: 3, new_trajectories: 4,
        replay_capacity: 8, initial_trajectories: 6, inner_iterations: 2,
        candidate_data: fresh, selection_budget: null}   # the paper's selection
agent: {params: {num_steps: 100, hidden_sizes: [8], update_epochs: 1, minibatch_size: 50}}
train: {total_steps: 1000, eval_every: 100000, eval_sets: 1}
"""


def test_one_iteration_by_phase_and_the_fill():
    b = estimate(load_plan_text(SPEC), episode_length=20)
    # train 2 × 100; candidates 3 fresh rollouts × 100; select 3 × n_η + (n_E − n_η) episodes
    assert b.iteration == {"train": 200, "candidate": 300, "select": (3 * 2 + 2) * 20}
    assert b.random_fill == 6 * 20 and b.per_iteration == 660
    assert any("one outer iteration (~660 steps) is more than 25%" in w for w in b.warnings())
    assert any("random fill (~120 steps) is more than 10%" in w for w in b.warnings())
    ppo = estimate(load_plan_text(SPEC, overrides={"train.method": "ppo"}), None)
    assert ppo.iteration == {"train": 100} and ppo.random_fill == 0 and not ppo.warnings()


def test_the_default_selection_and_fill():
    spec = load_spec_text(
        SPEC,
        overrides={
            "outer.candidate_data": "rollout",
            "outer.selection_budget": 0.2,
            "outer.initial_trajectories": None,
            "train.total_steps": 10_000,
        },
    )
    b = estimate(resolve(spec), episode_length=20)
    # no candidate rollouts; the race's allowance is 0.2 / 0.8 of the 200 training steps
    assert b.iteration == {"train": 200, "candidate": 0, "select": 50}
    # 2 % of 10,000 steps (200) and 4 sets of n_η = 2 (8 episodes), or 𝔅 (8) full: 8 × 20 = 160
    assert b.random_fill == 160 and not b.warnings()
    narrow = estimate(load_plan_text(SPEC, overrides={"outer.initial_trajectories": None}), 20)
    # 4 sets of 2 would take 160 steps; the fill stops at 10 % of 1,000 (5 episodes), and says so
    assert narrow.random_fill == 100
    (warning,) = [w for w in narrow.warnings() if "random fill" in w]
    assert "~5 whole episodes of ~20 steps within 10% of train.total_steps (100 steps)" in warning
    assert "fewer than 4 sets of metric.set_size 2" in warning and "train.total_steps" in warning


def test_a_stated_fill_stops_at_half_the_budget(tmp_path):
    # 40 random episodes of 40 steps (1,600) against a budget of 1,000: the fill stops at 500
    overrides = {"outer.initial_trajectories": 40, "train.total_steps": 1000}
    b = estimate(load_plan_text(SPEC, overrides=overrides), episode_length=40)
    assert b.random_fill == 500
    (warning,) = [w for w in b.warnings() if "initial_trajectories" in w]
    assert "asks for ~1,600 random steps, more than 50% of train.total_steps" in warning
    assert "stops at 500 steps" in warning
    # a run: 40 random episodes of at most 10 steps (~400) against a ceiling of 300 of 600
    run = {**overrides, "env.max_episode_steps": 10, "train.total_steps": 600}
    result = train(load_spec_text(SPEC, overrides=run), 0, tmp_path / "run", progress=False)
    with open(result.run_dir / "metrics.csv") as fh:
        first = next(csv.DictReader(fh))
    assert first["steps/random"] == "300"  # one env: the fill stopped at its 300th step


#: Pendulum never terminates: every episode lasts env.max_episode_steps
LONG = {"env.id": "Pendulum-v1", "env.max_episode_steps": 50, "train.method": "lr4gpm",
        "outer.initial_trajectories": None, "outer.candidates": 0}  # fmt: skip


def test_an_episode_longer_than_the_fill_s_ceiling_is_taken_whole(tmp_path):
    # 10 % of 300 steps is 30, shorter than one 50-step episode: the fill takes one whole
    # (a fill that stopped at 30 would hold none, and the first fit would have nothing to read)
    spec = load_spec_text(SPEC, overrides={**LONG, "train.total_steps": 300})
    b = estimate(resolve(spec), episode_length=50)
    assert b.random_fill == 50
    (warning,) = [w for w in b.warnings() if "random fill" in w]
    assert (
        "one whole episode (~50 steps) is longer than the random fill's ceiling, 10% of "
        "train.total_steps (30 steps)"
        in warning
        and "env.max_episode_steps" in warning
    )
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    with open(result.run_dir / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["steps/random"] == "50"
    assert rows[1]["reward/loss"] not in ("", "nan")  # the first fit read the fill's episode
    assert result.env_steps >= 300


def test_a_budget_shorter_than_one_episode_stops_with_what_to_change(tmp_path):
    from metricwrap.errors import RunError

    spec = load_spec_text(SPEC, overrides={**LONG, "train.total_steps": 40})
    with pytest.raises(RunError) as err:
        train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    message = str(err.value)
    assert "no episode ended within 40 env steps (train.total_steps)" in message
    assert "env.max_episode_steps" in message


@pytest.mark.parametrize("total", [1500, 1833])
def test_a_run_never_exceeds_total_steps_by_more_than_one_rollout(tmp_path, total):
    spec = load_spec_text(SPEC, overrides={"train.total_steps": total})
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    assert total <= result.env_steps <= total + 100  # one rollout: 100 steps × 1 env
    with open(result.run_dir / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    skipped = [r["candidates/skipped"] == "1.0" for r in rows[1:]]
    # full iterations first; at the end, the iterations that shrank to fit the budget
    assert skipped[0] is False and skipped[-1] is True
    assert skipped == sorted(skipped)
    log = (result.run_dir / "log.txt").read_text()
    assert "step budget: train.total_steps" in log and "random fill: ~" in log


@pytest.mark.parametrize("total", [1500, 1833])
def test_the_race_never_exceeds_total_steps_by_more_than_one_rollout(tmp_path, total):
    overrides = {"outer.selection_budget": 0.3, "outer.candidate_data": "rollout"}
    spec = load_spec_text(SPEC, overrides={**overrides, "train.total_steps": total})
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    assert total <= result.env_steps <= total + 100
    with open(result.run_dir / "metrics.csv") as fh:
        last = list(csv.DictReader(fh))[-1]
    used = int(last["steps/train"]) + int(last["steps/select"])
    assert int(last["steps/select"]) > 0 and int(last["steps/select"]) <= 0.3 * used + 40


def test_evaluation_by_default_keeps_within_its_share_and_ends_with_a_metric(tmp_path):
    # 1,000 steps: an allowance of 100 evaluation steps over 11 points (every 100 steps); a set
    # is 2 episodes. At episodes of 20 steps the share of a point (100 / points left) holds a
    # set only at 900 (50 for 2 points), and the last plays one: 80 steps
    defaults = {"train.eval_every": None, "train.eval_sets": None, "train.method": "ppo"}
    spec = load_spec_text(SPEC, overrides=defaults)
    b = estimate(resolve(spec), episode_length=20)
    assert b.evaluation == 80
    # a run plans by the env's stated limit (40) until it has seen an episode: 2 × 40 > 50 at
    # 900, so only the last evaluation plays
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    with open(result.run_dir / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    scored = [r for r in rows if r["metric"]]
    assert scored == [rows[-1]] and result.final_metric is not None
    assert 0 < int(rows[-1]["eval_steps"]) <= 2 * 40  # one set of two episodes of ≤ 40 steps
    stated = estimate(load_plan_text(SPEC), episode_length=20)  # eval_sets: 1, every 100,000
    assert stated.evaluation == 2 * 1 * 2 * 20  # at the start and at the end
