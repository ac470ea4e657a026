"""``metricwrap eval RUN --env ID --set env.…=…``: a trained policy scored on another env with
the run's spaces (sim-to-real, traffic not trained on), and refused on any other."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from metricwrap.errors import SpecError, UserError
from metricwrap.evaluation import evaluate_run
from metricwrap.train import train

ROOT = Path(__file__).resolve().parents[1]

# make run's spec cut to 10-step episodes and one PPO update: a run of seconds
IROKO_SHORT = {
    "env__kwargs__episode_s": 1.0,
    "env__max_episode_steps": 10,
    "train__total_steps": 256,
    "train__eval_every": 256,
    "train__eval_sets": 1,
}


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval_env") / "tiny"
    train(ROOT / "specs/tiny.yaml", run_dir=out, progress=False, train__total_steps=300)
    return out


@pytest.fixture(scope="module")
def iroko_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval_env") / "iroko"
    train(ROOT / "specs/iroko.yaml", run_dir=out, progress=False, **IROKO_SHORT)
    return out


@pytest.mark.filterwarnings("ignore:.*CartPole-v0 is out of date")
def test_an_env_with_the_same_spaces_scores_the_same_episodes(tiny_run):
    # CartPole-v0 is v1 with a 200-step limit; the spec's 100-step limit makes them one env
    _, own = evaluate_run(tiny_run, sets=2, seed=7)
    plan, other = evaluate_run(tiny_run, sets=2, seed=7, env_id="CartPole-v0")
    assert plan.spec.env.id == "CartPole-v0"
    assert other.score == own.score and other.stderr == own.stderr
    np.testing.assert_array_equal(other.nu_mean, own.nu_mean)


@pytest.mark.filterwarnings("ignore:.*CartPole-v0 is out of date")
def test_the_cli_evaluates_on_the_env_given(tiny_run):
    proc = run_cli("eval", str(tiny_run), "--sets", "2", "--seed", "7", "--env", "CartPole-v0")
    assert proc.returncode == 0, proc.stderr
    _, own = evaluate_run(tiny_run, sets=2, seed=7)
    assert "on the run's env with --env CartPole-v0" in proc.stdout
    assert f"metric ρ = {own.score:.6g} ± {own.stderr:.3g} (s.e. over 2 sets" in proc.stdout


def test_an_env_with_other_spaces_is_refused_in_one_located_line(tiny_run):
    proc = run_cli("eval", str(tiny_run), "--env", "Pendulum-v1")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert lines[0] == (
        f"error: {tiny_run / 'spec.yaml'}:4:1: env: --env Pendulum-v1 gives Pendulum-v1 an "
        "observation space Box(3,) float32 where the run's policy has Box(4,) float32 and an "
        "action space Box(1,) float32 where the run's policy has Discrete(2); a policy is "
        "evaluated only on an env with the observation and action spaces it was trained on"
    )


def test_only_env_settings_may_be_overridden(tiny_run):
    with pytest.raises(UserError, match=r"^--set agent\.params\.hidden_sizes: eval replaces only"):
        evaluate_run(tiny_run, env_overrides={"agent.params.hidden_sizes": [8]})


def test_iroko_on_traffic_it_was_not_trained_on(iroko_run):
    _, own = evaluate_run(iroko_run, sets=1, seed=3)
    same = evaluate_run(
        iroko_run, sets=1, seed=3, env_overrides={"env.kwargs.traffic": "stag_prob_0_2_3"}
    )[1]
    assert same.score == own.score  # the run's own pattern, given explicitly: the same episodes
    plan, stride = evaluate_run(
        iroko_run, sets=1, seed=3, env_overrides={"env.kwargs.traffic": "stride4"}
    )
    assert plan.spec.env.kwargs["traffic"] == "stride4"
    assert np.isfinite(stride.score) and stride.score != own.score
    # the same numbers through the command line
    proc = run_cli(
        "eval", str(iroko_run), "--sets", "1", "--seed", "3", "--set", "env.kwargs.traffic=stride4"
    )
    assert proc.returncode == 0, proc.stderr
    assert f"metric ρ = {stride.score:.6g}" in proc.stdout


def test_iroko_on_the_dumbbell_is_refused_its_spaces_are_four_hosts(iroko_run):
    with pytest.raises(SpecError) as caught:
        evaluate_run(
            iroko_run,
            env_overrides={"env.kwargs.topology": "dumbbell", "env.kwargs.traffic": "incast"},
        )
    assert str(caught.value).endswith(
        "env: --set env.kwargs.topology=dumbbell --set env.kwargs.traffic=incast gives "
        "metricwrap/Iroko-v0 an observation space Box(16,) float32 where the run's policy has "
        "Box(64,) float32 and an action space Box(4,) float32 where the run's policy has "
        "Box(16,) float32; a policy is evaluated only on an env with the observation and "
        "action spaces it was trained on"
    )
