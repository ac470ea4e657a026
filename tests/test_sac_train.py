"""The sac backend through the trainer: the plan's defaults for it, short real `metricwrap
train` runs on Pendulum (PPO's method on the env's reward, D = 1; LR4GPM with learned reward
components) and an exact resume through ``metricwrap train --resume``."""

from __future__ import annotations

import csv
import subprocess
import sys

import gymnasium as gym
import pytest
import torch

from metricwrap.evaluation import load_run_agent
from metricwrap.loader import load_plan_text
from metricwrap.reward.source import ExactReward
from metricwrap.train import checkpoint

PENDULUM = """\
name: pendulum_sac
env:
  id: Pendulum-v1
  num_envs: 1
  max_episode_steps: 50
metric:
  catalog: standard_rl
  params: {gamma: 0.99}
  set_size: 2
agent:
  backend: sac
  params:
    hidden_sizes: [16, 16]
    batch_size: 32
    steps_per_learn: 100
    learning_starts: 100
train:
  method: ppo
  total_steps: 400
  eval_every: 100
  eval_sets: 1
"""

LR4GPM = (
    PENDULUM.replace("  method: ppo\n", "  method: lr4gpm\n")
    .replace(
        "agent:\n",
        "reward:\n  decompose: learned\n  hidden_sizes: [16]\n  updates: 4\n"
        "outer:\n  initial_trajectories: 4\n  inner_iterations: 1\n  replay_capacity: 16\n"
        "agent:\n",
    )
    .replace("total_steps: 400", "total_steps: 600")
)


def _train(tmp_path, spec: str, name: str, *extra: str) -> list[dict]:
    path = tmp_path / f"{name}.yaml"
    path.write_text(spec)
    out = tmp_path / name
    cmd = [sys.executable, "-m", "metricwrap.cli", "train", str(path), "--out", str(out),
           "--no-progress", *extra]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    with open(out / "metrics.csv") as f:
        return list(csv.DictReader(f))


def test_lr4gpm_on_sac_defaults_to_no_candidates_unless_the_spec_says():
    plan = load_plan_text(LR4GPM)
    o = plan.spec.outer
    assert (o.candidates, o.candidate_data, o.selection_reuse) == (0, "fresh", False)
    stated = LR4GPM.replace("  inner_iterations: 1\n", "  inner_iterations: 1\n  candidates: 3\n")
    assert load_plan_text(stated).spec.outer.candidates == 3
    ppo = load_plan_text(LR4GPM.replace("backend: sac", "backend: ppo").replace(
        "  params:\n    hidden_sizes: [16, 16]\n    batch_size: 32\n    steps_per_learn: 100\n"
        "    learning_starts: 100\n", ""))  # fmt: skip
    assert ppo.spec.outer.candidates == 8  # other backends keep the spec's default


def test_decompose_auto_gives_sac_the_exact_per_step_reward():
    plan = load_plan_text(LR4GPM.replace("  decompose: learned\n", ""))
    exact = plan.reward.exact
    assert exact is not None and exact.dim == 1 and not exact.learns
    assert isinstance(ExactReward(exact), ExactReward)


def test_train_pendulum_env_reward(tmp_path):
    rows = _train(tmp_path, PENDULUM, "ppo_method")
    last = rows[-1]
    assert int(last["env_steps"]) == 400 and float(last["steps/train"]) == 400
    # 100 random steps, then one gradient step per env step: 100 a call after the first
    assert [float(r["updates"]) for r in rows[1:]] == [0.0, 100.0, 100.0, 100.0]
    assert float(last["buffer/transitions"]) == 400.0
    assert float(last["rho_hat_of_j_hat"]) < 0  # Pendulum's returns are negative
    assert 0 < float(last["alpha"]) < 1  # the temperature learned downwards from 1
    assert float(last["metric"]) < 0


def test_train_lr4gpm_learned_reward_on_sac(tmp_path):
    rows = _train(tmp_path, LR4GPM, "lr4gpm")
    last = rows[-1]
    assert int(last["env_steps"]) == 600
    assert float(last["steps/random"]) == 200  # 4 random episodes of 50 steps fill 𝔅
    assert float(last["steps/train"]) == 400 and float(last["steps/select"]) == 0
    # every finished training episode enters 𝔅 (no candidates, outer.rollout_trajectories):
    # 2 episodes of 50 steps a call of 100
    assert [float(r["buffer/added"]) for r in rows[1:]] == [2.0] * 4
    assert [float(r["updates"]) for r in rows[1:]] == [0.0, 100.0, 100.0, 100.0]


def test_resume_through_the_cli_continues_exactly(tmp_path):
    """A run stopped at 200 steps and resumed to 400 writes the same metrics and ends with
    the same policy and replay, to the bit, as the run that went to 400 at once."""
    whole = _train(tmp_path, PENDULUM, "whole")
    spec = tmp_path / "whole.yaml"
    part = tmp_path / "part"
    base = [sys.executable, "-m", "metricwrap.cli", "train", str(spec), "--no-progress"]
    subprocess.run(base + ["--out", str(part), "--steps", "200"], check=True,
                   capture_output=True, timeout=300)  # fmt: skip
    subprocess.run(base + ["--resume", str(part), "--set", "train.total_steps=400"],
                   check=True, capture_output=True, timeout=300)  # fmt: skip
    assert "resumed at iteration 2" in (part / "log.txt").read_text()
    with open(part / "metrics.csv") as f:
        resumed = list(csv.DictReader(f))
    keep = [k for k in whole[0] if not k.startswith("time/") and k not in ("wall_time", "fps")]
    assert [{k: r[k] for k in keep} for r in resumed] == [{k: r[k] for k in keep} for r in whole]
    a = checkpoint.load(tmp_path / "whole" / "policy.pt")["agent"]
    b = checkpoint.load(part / "policy.pt")["agent"]
    for key in ("actor", "critic", "critic_target"):
        assert all(torch.equal(a[key][n], b[key][n]) for n in a[key])
    a = checkpoint.load(tmp_path / "whole" / "checkpoint.pt")["agent"]
    b = checkpoint.load(part / "checkpoint.pt")["agent"]
    assert torch.equal(a["replay"]["columns"]["obs"], b["replay"]["columns"]["obs"])


def test_policy_file_keeps_the_policy_not_the_replay(tmp_path):
    """policy.pt holds the networks and α but not the replay or the optimiser moments (the
    checkpoint keeps those); the agent loaded from it acts as the trained one did."""
    _train(tmp_path, PENDULUM, "run")
    run = tmp_path / "run"
    policy = checkpoint.load(run / "policy.pt")["agent"]
    whole = checkpoint.load(run / "checkpoint.pt")["agent"]
    assert "replay" not in policy and "critic_optimizer" not in policy
    assert whole["replay"]["columns"]["obs"].shape[0] == 400
    assert (run / "policy.pt").stat().st_size < (run / "checkpoint.pt").stat().st_size / 2
    plan = load_plan_text(PENDULUM)
    obs = torch.linspace(-1, 1, 30).reshape(10, 3).numpy()
    from_policy = load_run_agent(run, plan, *_spaces())
    from_checkpoint = plan.training.backend.create(*_spaces(), 1, plan.training.agent_config, 0)
    from_checkpoint.load_state_dict(whole)
    assert len(from_policy.replay) == 0
    assert (from_policy.act(obs, True) == from_checkpoint.act(obs, True)).all()


def _spaces():
    env = gym.make("Pendulum-v1")
    return env.observation_space, env.action_space


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
