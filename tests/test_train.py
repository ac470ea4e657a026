"""Training end to end: determinism, a real kill -9 and resume, clear stops on bad data."""

import csv
import json
import os
import platform
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from metricwrap.errors import RunError, SpecError
from metricwrap.loader import load_plan_text, load_spec_text
from metricwrap.train import checkpoint, train

ROOT = Path(__file__).resolve().parents[1]

TINY = """\
name: tiny_pendulum
env:
  id: Pendulum-v1
  max_episode_steps: 40
metric:
  components:
    ret: "discounted_sum(reward, 0.99)"
    upright: "mean(obs[0] > 0.9)"
  aggregator: "ret / 100 + upright"
  set_size: 2
reward:
  decompose: learned  # the learned reward is what these tests exercise (auto: both exact)
  hidden_sizes: [16]
  updates: 4
  diversity: {weight: 0.01}
outer:
  batch_sets: 4
  extra_sets: 2
  candidates: 2
  new_trajectories: 3
  replay_capacity: 16
  initial_trajectories: 8
  inner_iterations: 1
agent:
  params: {num_steps: 128, minibatch_size: 64, update_epochs: 2, hidden_sizes: [16],
           learning_rate: 0.0008, critic_learning_rate: 0.001}
train:
  total_steps: 3000
  eval_every: 1000
  eval_sets: 2
"""

TIMING = ("wall_time", "fps")


def rows(run: Path) -> list[dict]:
    with open(run / "metrics.csv") as fh:
        return [
            {k: v for k, v in r.items() if k not in TIMING and not k.startswith("time/")}
            for r in csv.DictReader(fh)
        ]


PAPER_SELECTION = {
    "outer.candidate_data": "fresh",
    "outer.selection_budget": None,
    "outer.selection_reuse": False,
}


def test_same_seed_same_metrics(tmp_path):
    spec = load_spec_text(TINY, overrides=PAPER_SELECTION)  # fixed step counts per iteration
    a = train(spec, seed=3, run_dir=tmp_path / "a", progress=False)
    b = train(spec, seed=3, run_dir=tmp_path / "b", progress=False)
    ra, rb = rows(a.run_dir), rows(b.run_dir)
    assert ra == rb and len(ra) >= 5
    # every step is counted, by phase
    last = ra[-1]
    parts = sum(int(last[f"steps/{p}"]) for p in ("random", "train", "candidate", "select"))
    assert int(last["env_steps"]) == parts >= 3000
    assert int(last["total_steps"]) == parts + int(last["eval_steps"])
    # m = 2 fresh 128-step rollouts in every iteration but those that shrank to fit the budget
    full = sum(r["candidates/skipped"] != "1.0" for r in ra[1:])
    assert int(last["steps/candidate"]) == 2 * 128 * full
    assert int(last["steps/train"]) == 128 * (len(ra) - 1)
    c = train(spec, seed=4, run_dir=tmp_path / "c", progress=False)
    assert rows(c.run_dir) != ra


def test_the_default_selection_is_deterministic_too(tmp_path):
    spec = load_spec_text(TINY)  # the race, the winner's episodes reused
    a = train(spec, seed=3, run_dir=tmp_path / "a", progress=False)
    b = train(spec, seed=3, run_dir=tmp_path / "b", progress=False)
    ra = rows(a.run_dir)
    assert ra == rows(b.run_dir)
    assert float(ra[-1]["steps/select_reused"]) > 0 and int(ra[-1]["steps/candidate"]) == 0


def test_run_directory_is_complete(tmp_path):
    result = train(load_spec_text(TINY), seed=0, run_dir=tmp_path / "run", progress=False)
    for name in ("spec.yaml", "metrics.csv", "checkpoint.pt", "policy.pt", "log.txt"):
        assert (result.run_dir / name).exists(), name
    assert any((result.run_dir / "tb").iterdir())
    state = checkpoint.load(result.run_dir / "checkpoint.pt")  # weights_only: no code runs
    assert set(state) >= {"agent", "reward", "buffer", "rng", "counter", "iteration"}
    assert result.final_metric is not None and np.isfinite(result.final_metric)


@pytest.mark.slow
def test_kill_9_then_resume_continues_exactly(tmp_path):
    spec_file = tmp_path / "tiny.yaml"
    spec_file.write_text(TINY.replace("total_steps: 3000", "total_steps: 12000"))
    reference = tmp_path / "reference"
    cmd = [
        sys.executable,
        "-m",
        "metricwrap.cli",
        "train",
        str(spec_file),
        "--seed",
        "5",
        "--no-progress",
    ]
    subprocess.run(cmd + ["--out", str(reference)], check=True, capture_output=True, timeout=300)

    run = tmp_path / "killed"
    proc = subprocess.Popen(
        cmd + ["--out", str(run)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline:
        if (run / "checkpoint.pt").exists():
            try:
                if checkpoint.load(run / "checkpoint.pt")["iteration"] >= 3:
                    break
            except Exception:  # noqa: BLE001 - being replaced this instant; the rename is atomic
                pass
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (run / "policy.pt").exists(), "the run finished before it could be killed"
    killed_at = checkpoint.load(run / "checkpoint.pt")["iteration"]
    text = (run / "metrics.csv").read_text()
    assert (
        text.endswith("\n") or text.count("\n") >= 1
    )  # at most a torn last line, dropped on resume

    subprocess.run(
        [
            sys.executable,
            "-m",
            "metricwrap.cli",
            "train",
            str(spec_file),
            "--resume",
            str(run),
            "--no-progress",
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    log = (run / "log.txt").read_text()
    assert "resumed at iteration" in log
    # the code each segment ran is in the log: the start's and the resume's
    code = [line for line in log.splitlines() if " code: metricwrap " in line]
    assert len(code) == 2 and f"torch {torch.__version__}" in code[1]
    software = json.loads((run / "run.json").read_text())["software"]
    assert software["numpy"] == np.__version__ and software["metricwrap"] in code[0]
    assert killed_at >= 3
    assert rows(run) == rows(reference)


class NaNAfter(gym.Wrapper):
    def __init__(self, env, after):
        super().__init__(env)
        self.after, self.t = after, 0

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.t += 1
        if self.t > self.after:
            obs = obs * np.nan
        return obs, r, term, trunc, info


gym.register(
    "NaNPendulum-v0",
    entry_point=lambda **k: NaNAfter(gym.make("Pendulum-v1", max_episode_steps=40), 600),
)


def test_nan_observation_stops_with_a_clear_message_and_a_good_checkpoint(tmp_path):
    spec = load_spec_text(
        TINY.replace("id: Pendulum-v1", "id: NaNPendulum-v0").replace(
            "  max_episode_steps: 40\n", ""
        )
    )
    with pytest.raises(RunError, match="non-finite observation") as err:
        train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    assert "last good checkpoint" in str(err.value)
    state = checkpoint.load(tmp_path / "run" / "checkpoint.pt")
    assert state["iteration"] == int(
        rows(tmp_path / "run")[-1]["iteration"]
    )  # log and checkpoint agree
    assert "stopped:" in (tmp_path / "run" / "log.txt").read_text()


def test_nan_metric_component_names_the_component(tmp_path):
    spec = load_plan_text(
        TINY.replace('upright: "mean(obs[0] > 0.9)"', 'upright: "log(mean(obs[0] > 2))"'),
        "tiny.yaml",
    )
    # found by the preflight on one random episode, located, before a run directory exists
    with pytest.raises(SpecError, match="metric.components.upright: 'log") as err:
        train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    assert err.value.path == "metric.components.upright" and err.value.line is not None
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("method", ["ppo", "single_reward", "reinforce"])
def test_baselines_run_through_the_same_trainer(tmp_path, method):
    spec = load_spec_text(TINY + f"  method: {method}\n")
    result = train(spec, seed=0, run_dir=tmp_path / method, progress=False)
    assert result.env_steps >= 3000 and np.isfinite(result.final_metric)


def test_engineered_reward_replaces_the_env_reward(tmp_path):
    spec = load_spec_text(
        TINY + '  method: ppo\n  engineered_reward: "obs[0] - 0.1 * abs(action[0])"\n'
    )
    result = train(spec, seed=0, run_dir=tmp_path / "eng", progress=False)
    assert np.isfinite(result.final_metric)


def test_rollout_window_bootstraps_at_its_end():
    from metricwrap.agents import Rollout

    T, N, D = 6, 1, 1
    values = torch.arange(T, dtype=torch.float32).reshape(T, N, D)
    ro = Rollout(
        obs=torch.zeros(T, N, 2),
        actions=torch.zeros(T, N, 1),
        env_actions=torch.zeros(T, N, 1),
        logprobs=torch.zeros(T, N),
        values=values,
        terminated=torch.zeros(T, N, dtype=torch.bool),
        truncated=torch.zeros(T, N, dtype=torch.bool),
        bootstrap_values=torch.zeros(T, N, D),
        next_value=torch.full((N, D), 99.0),
        env_reward=torch.zeros(T, N),
        episode_start=torch.zeros(T, N, dtype=torch.bool),
    )
    w = ro.window(1, 3)
    assert w.num_steps == 3 and w.values[:, 0, 0].tolist() == [1.0, 2.0, 3.0]
    assert w.next_value.item() == 4.0
    assert ro.window(3, 3).next_value.item() == 99.0


@pytest.mark.slow
def test_cli_train_reacher_20000_steps(tmp_path):
    out = tmp_path / "reacher"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "metricwrap.cli",
            "train",
            "specs/reacher.yaml",
            "--steps",
            "20000",
            "--out",
            str(out),
            "--no-progress",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "final metric" in proc.stdout
    # Behaviour is pinned across refactors: the same metric column, step counts and stats as
    # the run recorded before the restructure of the trainer (tests/fixtures), bit for bit,
    # where the CPU model and library builds are those it was recorded with — up to the last
    # iteration, which now shrinks to fit train.total_steps (the fixture's overshot it by
    # 4,584 steps; metricwrap.budget: never more than one rollout, 1,024 steps here).
    fixture = ROOT / "tests/fixtures/reacher_20k_seed0_metrics.csv"
    with open(fixture) as fh:
        before = list(csv.DictReader(fh))[:-1]
    after = rows(out)
    assert 20_000 <= int(after[-1]["env_steps"]) <= 20_000 + 1024
    after = after[:-1]
    assert [r["env_steps"] for r in after] == [r["env_steps"] for r in before]
    recorded = json.loads((ROOT / "tests/fixtures/reacher_20k_seed0.json").read_text())
    here = {"cpu": _cpu_model(), "torch": torch.__version__, "numpy": np.__version__}
    if any(recorded[k] != v for k, v in here.items()):
        pytest.skip(f"bit-exact comparison needs {recorded}; this machine has {here}")
    for column in ("metric", "metric_se", "nu/ret", "policy_loss", "reward/loss"):
        assert [r[column] for r in after] == [r[column] for r in before], column


def _cpu_model() -> str:
    info = Path("/proc/cpuinfo")
    for line in info.read_text().splitlines() if info.exists() else []:
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def test_lr4gpm_on_a_discrete_action_env(tmp_path):
    spec = load_spec_text(
        TINY.replace("id: Pendulum-v1", "id: CartPole-v1").replace(
            'upright: "mean(obs[0] > 0.9)"', 'upright: "mean(abs(obs[2]) < 0.05)"'
        )
    )
    result = train(spec, seed=0, run_dir=tmp_path / "cartpole", progress=False)
    assert result.env_steps >= 3000 and np.isfinite(result.final_metric)


def test_single_reward_with_a_known_form_spec_learns_a_polynomial(tmp_path):
    spec = load_spec_text(
        TINY.replace("  updates: 4\n", "  updates: 4\n  aggregator: {family: known_form}\n")
        + "  method: single_reward\n"
    )
    result = train(spec, seed=0, run_dir=tmp_path / "single", progress=False)
    assert np.isfinite(result.final_metric)


def test_a_run_off_a_terminal_prints_one_line_per_evaluation_and_warns_of_a_poor_fit(tmp_path):
    """Off a terminal (a log file, CI) the run prints each evaluation as one plain line, the
    same as log.txt holds, and says once, naming the fields, when the reward fit does worse on
    new episodes than predicting their mean (reward/heldout > 1)."""
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", "train", "specs/tiny.yaml", "--steps", "3000",
         "--set", "train.method=single_reward", "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "\x1b[" not in proc.stdout  # no live bar, no ANSI codes
    printed = [line for line in proc.stdout.splitlines() if line.startswith("eval: ")]
    logged = [
        line.split(" ", 2)[2]
        for line in (out / "log.txt").read_text().splitlines()
        if " eval: " in line
    ]
    with open(out / "metrics.csv") as fh:
        evaluations = [r for r in csv.DictReader(fh) if r["metric"]]
    assert printed == logged and len(printed) == len(evaluations) > 1
    assert printed[0].startswith("eval: iteration 0, env steps 152 (random 152; + ")
    heldout = [float(r["reward/heldout"]) for r in evaluations if r.get("reward/heldout")]
    warnings = [line for line in proc.stdout.splitlines() if "reward fit does worse" in line]
    assert len(warnings) == (1 if max(heldout) > 1 else 0)
    if warnings:
        assert "outer.replay_capacity" in warnings[0] and "reward.fit_loss: rrd" in warnings[0]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """tiny.yaml at 12,000 steps, seed 5, run through to the end."""
    out = tmp_path_factory.mktemp("uninterrupted") / "run"
    subprocess.run(SIGNALLED + ["--out", str(out)], cwd=ROOT, check=True, capture_output=True,
                   timeout=300)  # fmt: skip
    return rows(out)


SIGNALLED = [sys.executable, "-m", "metricwrap.cli", "train", "specs/tiny.yaml", "--steps",
             "12000", "--seed", "5", "--no-progress"]  # fmt: skip


# ten moments of the run (iterations 1 to 40 of its 47), drawn once, each signal at five
MOMENTS = [
    (signal.SIGINT if k % 2 else signal.SIGTERM, after)
    for k, after in enumerate(sorted(random.Random(0).sample(range(1, 40), 10)))
]


@pytest.mark.parametrize("sig,after", MOMENTS)
def test_a_signal_stops_the_run_after_a_checkpoint_and_it_resumes_exactly(
    tmp_path, sig, after, uninterrupted
):
    out = tmp_path / "run"
    proc = subprocess.Popen(SIGNALLED + ["--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if (out / "metrics.csv").exists() and len(rows(out)) > after:
            break
        time.sleep(0.05)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, stderr
    assert stderr.count("\n") == 2  # "stopping after …", then the one line of the stop
    assert f"stopped by {signal.Signals(sig).name} at iteration" in stderr
    assert f"continue with metricwrap train specs/tiny.yaml --resume {out}" in stderr
    assert not (out / ".lock").exists()
    state = checkpoint.load(out / "checkpoint.pt")
    assert state["iteration"] == int(rows(out)[-1]["iteration"])  # nothing trained is lost
    assert f"stopped: stopped by {signal.Signals(sig).name}" in (out / "log.txt").read_text()
    subprocess.run(SIGNALLED + ["--resume", str(out)], cwd=ROOT, check=True,
                   capture_output=True, timeout=300)  # fmt: skip
    assert rows(out) == uninterrupted  # bit for bit, wall times aside


def test_the_best_evaluation_s_policy_is_kept_and_every_policy_file_is_checksummed(tmp_path):
    result = train(load_spec_text(TINY), seed=0, run_dir=tmp_path / "run", progress=False)
    scored = [r for r in rows(result.run_dir) if r["metric"]]
    top = max(scored, key=lambda r: float(r["metric"]))  # the first of equals is kept
    best = checkpoint.load(result.run_dir / "best.pt")
    assert best["best"]["metric"] == float(top["metric"])
    assert best["best"]["iteration"] == int(top["iteration"])
    final = checkpoint.load(result.run_dir / "policy.pt")  # verified: header and sha256
    assert (result.run_dir / "policy.pt").read_bytes().startswith(checkpoint.MAGIC)
    assert set(final) >= {"agent", "spec"} and set(best) >= {"agent", "spec", "best"}
    assert not (result.run_dir / "policy.pt.prev").exists()


def test_metricwrap_train_in_python_takes_a_file_with_overrides_and_returns_the_run(tmp_path):
    import metricwrap

    run = metricwrap.train("specs/tiny.yaml", seed=2, run_dir=tmp_path / "run", progress=False,
                           train__total_steps=600, agent__params__num_steps=128)  # fmt: skip
    records = run.records()
    assert records == [
        {k: (float(v) if v != "" else None) for k, v in r.items()}
        for r in csv.DictReader(open(run.run_dir / "metrics.csv"))
    ]
    assert records[-1]["env_steps"] == run.env_steps and records[-1]["metric"] == run.final_metric
    assert run.act(np.zeros((3, 4), np.float32)).shape == (3,)  # a batch of CartPole actions
    plan, ev = metricwrap.evaluate_run(run.run_dir, sets=1)
    assert plan.spec.train.total_steps == 600 and plan.spec.agent.params["num_steps"] == 128
    with pytest.raises(TypeError, match="set fields of a spec file"):
        metricwrap.train(plan.spec, train__total_steps=10)


def test_a_metric_the_same_on_every_set_is_said_to_be_flat_not_a_poor_fit(tmp_path):
    flat = TINY.replace('upright: "mean(obs[0] > 0.9)"', 'upright: "max(obs[0] > 5)"')
    flat = flat.replace('aggregator: "ret / 100 + upright"', 'aggregator: "upright"')
    assert 'aggregator: "upright"' in flat
    spec = load_spec_text(flat, overrides={"reward.shaping": "none"})  # tests/test_shaping.py
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    fits = [r for r in rows(result.run_dir) if r.get("reward/loss")]
    assert fits and all(r["reward/flat"] == "1.0" and r["reward/heldout"] == "nan" for r in fits)
    log = (result.run_dir / "log.txt").read_text()
    assert log.count("warning: ρ is the same on every set of episodes in 𝔅") == 1
    assert "reward fit does worse" not in log


def test_a_phase_s_time_is_summed_over_the_inner_iterations_and_the_fill_is_timed(
    tmp_path, monkeypatch
):
    """metrics.csv's time/rollout is the iteration's whole rollout time (two inner
    iterations: twice one's), and the first row holds the random fill's, inside wall_time."""
    from metricwrap.agents.ppo.agent import PPOAgent

    learn = PPOAgent.learn

    def timed(self, *args, **kwargs):
        learned = learn(self, *args, **kwargs)
        if "time/rollout" in learned.stats:
            learned.stats["time/rollout"] = 0.25  # a known time per inner iteration
        return learned

    monkeypatch.setattr(PPOAgent, "learn", timed)
    spec = load_spec_text(TINY.replace("inner_iterations: 1", "inner_iterations: 2"))
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    with open(result.run_dir / "metrics.csv") as fh:
        table = list(csv.DictReader(fh))
    inner = [float(r["time/rollout"]) for r in table[1:] if r["time/rollout"]]
    assert inner and set(inner[:-1]) == {0.5}  # the last iteration may shrink to one
    fill = float(table[0]["time/random_fill"])
    assert 0 < fill <= float(table[0]["wall_time"]) + 1e-3


def test_reward_fit_rows_has_each_gradient_step_back_propagate_that_many_steps_of_a_trajectory(
    tmp_path, monkeypatch
):
    from metricwrap.reward import refit

    read = []
    gather = refit.SampledRows.gather

    def recorded(self, sets, gamma):
        batch = gather(self, sets, gamma)
        lengths = [len(self.obs[i]) for i in np.unique(sets)]
        assert len(batch.obs) == sum(lengths)  # the loss's value: every row
        read.append((len(batch.sampled.obs), sum(min(n, 8) for n in lengths), max(lengths)))
        return batch

    monkeypatch.setattr(refit.SampledRows, "gather", recorded)
    spec = load_spec_text(TINY, "t.yaml", {"reward.fit_rows": 8, "train.total_steps": 600})
    train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    assert read and all(rows == expected for rows, expected, _ in read)
    assert max(longest for *_, longest in read) == 40  # episodes of 40 steps, 8 rows read
    with pytest.raises(SpecError, match="reward.fit_rows: RRD decomposes"):
        load_spec_text(TINY, "t.yaml", {"reward.fit_rows": 8, "reward.fit_loss": "rrd"})


CLOCKS = ("wall_time", "fps")  # metrics.csv's wall-clock columns (with every time/*)


def _rows_read(tmp_path, monkeypatch, name: str, sets: dict) -> tuple[list, list[dict]]:
    """Rows of each batch r_ψ's fit reads in a TINY run with ``sets`` (with whether it was
    back-propagated through), and its metrics.csv."""
    from metricwrap.reward import learner

    read = []
    discounted = learner.RewardLearner._discounted

    def recorded(self, batch, *args, **kwargs):
        read.append((len(batch.obs), torch.is_grad_enabled()))  # rows, and back-propagated?
        return discounted(self, batch, *args, **kwargs)

    monkeypatch.setattr(learner.RewardLearner, "_discounted", recorded)
    spec = load_spec_text(TINY, "t.yaml", {"train.total_steps": 1500, **sets})
    train(spec, seed=0, run_dir=tmp_path / name, progress=False)
    monkeypatch.undo()
    with open(tmp_path / name / "metrics.csv") as fh:
        rows = [
            {k: v for k, v in row.items() if not k.startswith("time/") and k not in CLOCKS}
            for row in csv.DictReader(fh)
        ]
    return read, rows


def test_fit_rows_reads_episodes_of_at_most_that_many_steps_whole_bit_for_bit(
    tmp_path, monkeypatch
):
    """TINY's 40-step episodes: fit_rows 64 and null (every step) are the same run."""
    sampled, sampled_rows = _rows_read(tmp_path, monkeypatch, "rows64", {"reward.fit_rows": 64})
    every, every_rows = _rows_read(tmp_path, monkeypatch, "every", {"reward.fit_rows": None})
    assert sampled and sampled == every and all(n % 40 == 0 for n, _ in sampled)
    assert sampled_rows == every_rows and len(sampled_rows) > 1


def test_fit_rows_back_propagates_64_rows_of_a_longer_episode(tmp_path, monkeypatch):
    sets = {"env.max_episode_steps": 100}
    sampled, _ = _rows_read(tmp_path, monkeypatch, "rows64", {**sets, "reward.fit_rows": 64})
    every, _ = _rows_read(tmp_path, monkeypatch, "every", {**sets, "reward.fit_rows": None})
    # the gradient through 64 of each trajectory's 100 steps, the loss's value on all 100
    assert any(grad for _, grad in sampled) and all(n % 64 == 0 for n, grad in sampled if grad)
    assert all(n % 100 == 0 for n, grad in sampled if not grad)
    assert every and all(n % 100 == 0 for n, _ in every)
