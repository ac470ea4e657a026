"""Run-directory integrity: a run killed or damaged at any point is resumed exactly, refused
with one clear line, or reported as never started — never silently half-applied."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from metricwrap.cli import main
from metricwrap.errors import RunError, UserError
from metricwrap.loader import load_spec
from metricwrap.train import checkpoint, train
from metricwrap.train.rundir import RunDir, is_finished

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "specs" / "tiny.yaml"  # 256 steps per iteration; eval every 512
TIMING = ("wall_time", "fps")


def rows(run: Path) -> list[dict]:
    with open(run / "metrics.csv") as fh:
        return [
            {k: v for k, v in r.items() if k not in TIMING and not k.startswith("time/")}
            for r in csv.DictReader(fh)
        ]


def tiny(steps: int):
    return load_spec(TINY, {"train.total_steps": steps})


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A finished 768-step run (checkpoints at iterations 3 and 2) and the reference
    1024-step run that resuming it to 1024 steps must reproduce row for row."""
    base = tmp_path_factory.mktemp("runs")
    train(tiny(768), seed=0, run_dir=base / "short", progress=False)
    train(tiny(1024), seed=0, run_dir=base / "reference", progress=False)
    return base


def cli(*args: str) -> int:
    try:
        main(list(args))
    except SystemExit as ex:
        return int(ex.code or 0)
    return 0


def test_spec_and_manifest_exist_before_the_first_step(tmp_path, monkeypatch):
    import metricwrap.train.run as run_module

    class Killed(Exception):
        pass

    def killed_while_building(*args, **kwargs):
        raise Killed  # as if kill -9 arrived while the envs were being built

    monkeypatch.setattr(run_module, "Trainer", killed_while_building)
    with pytest.raises(Killed):
        train(tiny(512), seed=4, run_dir=tmp_path / "run", progress=False)
    manifest = json.loads((tmp_path / "run" / "run.json").read_text())
    assert manifest["seed"] == 4 and manifest["resolved"]["train"]["seed"] == 4
    assert load_spec(tmp_path / "run" / "spec.yaml").train.seed == 4
    monkeypatch.undo()
    # resumable: no checkpoint yet, so it starts from scratch with the stored spec
    assert cli("train", str(TINY), "--resume", str(tmp_path / "run"), "--no-progress") == 0
    assert [r["iteration"] for r in rows(tmp_path / "run")] == ["0", "1", "2"]


def test_a_run_that_never_started_is_reported(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert cli("train", str(TINY), "--resume", str(tmp_path / "empty")) == 2
    err = capsys.readouterr().err
    assert "was never started" in err and f"--out {tmp_path / 'empty'}" in err


def damage_truncate(p: Path) -> None:
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def damage_random(p: Path) -> None:
    p.write_bytes(np.random.default_rng(0).bytes(p.stat().st_size))


def damage_empty(p: Path) -> None:
    p.write_bytes(b"")


def damage_bit(p: Path) -> None:
    data = bytearray(p.read_bytes())
    data[-200] ^= 0x01  # a flipped bit inside the tensor data
    p.write_bytes(bytes(data))


def damage_delete(p: Path) -> None:
    p.unlink()


@pytest.mark.parametrize(
    "damage",
    [damage_truncate, damage_random, damage_empty, damage_bit, damage_delete],
    ids=lambda f: f.__name__.removeprefix("damage_"),
)
def test_damaged_checkpoint_falls_back_to_the_previous_one(runs, tmp_path, damage):
    run = tmp_path / "run"
    shutil.copytree(runs / "short", run)
    assert checkpoint.load(run / "checkpoint.pt")["iteration"] == 3
    assert checkpoint.load(run / "checkpoint.pt.prev")["iteration"] == 2
    damage(run / "checkpoint.pt")
    spec = load_spec(run / "spec.yaml", {"train.total_steps": 1024})
    train(spec, run_dir=run, resume=True, progress=False)
    log = (run / "log.txt").read_text()
    assert "resumed at iteration 2" in log
    if damage is not damage_delete:
        assert "skipped a damaged checkpoint" in log
    # metrics.csv cut back to iteration 2, then the same rows as an uninterrupted run
    assert rows(run) == rows(runs / "reference")


def test_no_good_checkpoint_is_a_clear_error(runs, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(runs / "short", run)
    damage_random(run / "checkpoint.pt")
    damage_truncate(run / "checkpoint.pt.prev")
    with pytest.raises(RunError) as err:
        train(load_spec(run / "spec.yaml"), run_dir=run, resume=True, progress=False)
    message = str(err.value)
    assert "no good checkpoint" in message and "not a metricwrap checkpoint" in message
    assert "truncated" in message and "cannot be resumed" in message


def test_checkpoint_detects_each_kind_of_damage(tmp_path):
    path = tmp_path / "c.pt"
    checkpoint.save_atomic({"iteration": 7}, path)
    assert checkpoint.load(path) == {"iteration": 7}
    for damage, why in [
        (damage_bit, "checksum mismatch"),
        (damage_truncate, "truncated"),
        (damage_empty, "empty"),
        (damage_random, "not a metricwrap checkpoint"),
    ]:
        checkpoint.save_atomic({"iteration": 7, "w": list(range(100))}, path)
        damage(path)
        with pytest.raises(checkpoint.DamagedCheckpoint, match=why):
            checkpoint.load(path)


@pytest.mark.parametrize(
    "edit, key",
    [
        ("learning_rate: 0.0003", "agent.params.learning_rate"),
        ("seed: 0", "train.seed"),
        ("num_envs: 1", "env.num_envs"),
        ("method: ppo", "train.method"),
    ],
)
def test_resume_refuses_an_edited_spec(runs, tmp_path, capsys, edit, key):
    run = tmp_path / "run"
    shutil.copytree(runs / "short", run)
    spec_file = run / "spec.yaml"
    text = spec_file.read_text()
    assert edit in text
    changed = {
        "learning_rate: 0.0003": "learning_rate: 0.001",
        "seed: 0": "seed: 5",
        "num_envs: 1": "num_envs: 2",
        "method: ppo": "method: reinforce",
    }[edit]
    spec_file.write_text(text.replace(edit, changed))
    before = (run / "metrics.csv").read_text()
    assert cli("train", str(TINY), "--resume", str(run), "--no-progress") == 2
    err = capsys.readouterr().err
    assert "differs from the one the run started with" in err and key in err
    assert (run / "metrics.csv").read_text() == before  # nothing half-applied


def test_resume_may_extend_total_steps(runs, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(runs / "short", run)
    before = rows(run)
    assert cli("train", str(TINY), "--resume", str(run), "--steps", "1024", "--no-progress") == 0
    after = rows(run)
    # the finished run's rows kept as they were (its last one was a final evaluation, so the
    # continuation is not the uninterrupted 1024-step run), one new iteration, no repeats
    assert after[:4] == before and [r["iteration"] for r in after] == ["0", "1", "2", "3", "4"]
    assert after[-1]["env_steps"] == "1024"


def test_resume_refuses_a_different_spec_given(runs, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(runs / "short", run)
    other = tmp_path / "other.yaml"
    other.write_text(TINY.read_text().replace("hidden_sizes: [16]", "hidden_sizes: [32]"))
    assert cli("train", str(other), "--resume", str(run), "--no-progress") == 2
    assert "agent.params.hidden_sizes" in capsys.readouterr().err


def test_a_second_train_on_a_locked_directory_is_refused(tmp_path):
    holder = RunDir(tmp_path / "run")
    holder.lock()
    try:
        with pytest.raises(UserError, match="in use by another metricwrap train"):
            train(tiny(512), run_dir=tmp_path / "run", progress=False)
        assert "pid" in (tmp_path / "run" / ".lock").read_text()
    finally:
        holder.unlock()
    assert not (tmp_path / "run" / ".lock").exists()  # released: the file goes with the lock


def test_a_fresh_train_over_a_finished_run_is_refused(runs, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(runs / "short", run)
    with pytest.raises(UserError, match="already holds a run with a checkpoint"):
        train(tiny(512), run_dir=run, progress=False)


def test_a_finished_run_without_its_heavy_files_keeps_its_record(runs, tmp_path, capsys):
    # as a copy without its heavy files holds it: metrics.csv, log.txt, spec.yaml, no policy.pt
    # or checkpoint.pt. A fresh start would have cleared its metrics.csv; a resume would have
    # started from scratch over it.
    run = tmp_path / "run"
    shutil.copytree(runs / "short", run, ignore=shutil.ignore_patterns("*.pt", "*.prev", "tb"))
    before = (run / "metrics.csv").read_bytes()
    assert not (run / "policy.pt").exists() and RunDir(run).finished()
    assert not is_finished(tmp_path / "elsewhere") and not (tmp_path / "elsewhere").exists()
    assert cli("train", str(TINY), "--out", str(run), "--no-progress") == 2
    assert "already holds a finished run" in capsys.readouterr().err
    assert cli("train", str(TINY), "--resume", str(run), "--no-progress") == 2
    assert "holds a finished run without its checkpoint" in capsys.readouterr().err
    assert (run / "metrics.csv").read_bytes() == before


class RaiseAfter(gym.Wrapper):
    def __init__(self, env, after):
        super().__init__(env)
        self.after, self.t = after, 0

    def step(self, action):
        self.t += 1
        if self.t > self.after:
            raise ValueError("simulator diverged")
        return self.env.step(action)


gym.register(
    "RaisingCartPole-v0",
    entry_point=lambda **k: RaiseAfter(gym.make("CartPole-v1", max_episode_steps=100), 30),
)


def test_env_exception_names_env_step_episode_and_no_checkpoint(tmp_path):
    spec = load_spec(TINY, {"env.id": "RaisingCartPole-v0", "env.max_episode_steps": None})
    with pytest.raises(RunError) as err:
        train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    message = str(err.value)
    assert message.startswith("env RaisingCartPole-v0, step 31, episode ")
    assert "step() raised ValueError: simulator diverged" in message
    assert "no checkpoint was written yet" in message  # it failed in the random fill
    assert not checkpoint.exists(tmp_path / "run" / "checkpoint.pt")
    assert "stopped: env RaisingCartPole-v0" in (tmp_path / "run" / "log.txt").read_text()


def test_metrics_log_refuses_rows_under_another_header(tmp_path):
    from metricwrap.train.rundir import MetricsLog

    path = tmp_path / "metrics.csv"
    log = MetricsLog(path, ["iteration", "metric", "nu/a"])
    log.append({"iteration": 0, "metric": 1.5, "nu/a": 2.0})
    assert MetricsLog(path, ["iteration", "metric", "nu/a"]).read() == [
        {"iteration": "0", "metric": "1.5", "nu/a": "2.0"}
    ]
    with pytest.raises(RunError, match="other columns than this run writes"):
        MetricsLog(path, ["iteration", "metric", "nu/a", "nu/b"])
