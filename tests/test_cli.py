"""The CLI's commands, as a user runs them: check, schema, eval, plot."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from metricwrap.cli import main
from metricwrap.plot import aggregate, plot_runs

ROOT = Path(__file__).resolve().parents[1]

SPEC = """\
env:
  id: Pendulum-v1
  max_episode_steps: 20
metric:
  components:
    ret: "discounted_sum(reward, 0.99)"
    extra: "{extra}"
  aggregator: "ret + extra"
"""


def run_cli(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def test_check_prints_curvature_and_random_policy_values():
    proc = run_cli("check", "specs/hopper.yaml", "--episodes", "2")
    assert proc.returncode == 0, proc.stderr
    out = " ".join(proc.stdout.split())  # rich wraps long lines
    assert "curvature of ρ: affine" in out and "sufficient, not necessary" in out
    assert "uniformly random policy, 2 episodes" in out and "ρ(mean ν) =" in out


def test_check_names_a_missing_info_field(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(SPEC.format(extra="mean(info.lane_offset)"))
    proc = run_cli("check", str(spec))
    assert proc.returncode == 2
    assert "metric.components.extra" in proc.stderr and "info.lane_offset" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_check_names_a_nan_component(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(SPEC.format(extra="log(min(reward) - 100)"))
    proc = run_cli("check", str(spec))
    assert proc.returncode == 2
    assert "metric.components.extra" in proc.stderr and "nan" in proc.stderr


def test_override_of_a_key_absent_from_the_file_is_located(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(SPEC.format(extra="sum(reward)"))
    proc = run_cli("check", str(spec), "--set", "agent.params.learnin_rate=0.1")
    assert proc.returncode == 2, proc.stderr
    assert "agent.params.learnin_rate" in proc.stderr and "Traceback" not in proc.stderr


def test_user_error_text_keeps_brackets(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(SPEC.format(extra="sum(reward)") + "reward:\n  hidden_sizes: [a]\n")
    proc = run_cli("check", str(spec))
    assert proc.returncode == 2 and "'a'" in proc.stderr


def test_schema_is_json_schema_of_the_spec(capsys):
    main(["schema"])
    schema = json.loads(capsys.readouterr().out)
    assert set(schema["properties"]) >= {"env", "metric", "reward", "outer", "agent", "train"}
    assert "metric.concave" not in schema and "MetricSpec" in schema["$defs"]


def write_run(path: Path, steps, values):
    path.mkdir(parents=True)
    lines = ["iteration,env_steps,metric"] + [
        f"{i},{s},{v}" for i, (s, v) in enumerate(zip(steps, values))
    ]
    (path / "metrics.csv").write_text("\n".join(lines) + "\n")


def test_plot_aggregates_seeds_with_se_and_sd(tmp_path):
    write_run(tmp_path / "exp/ppo-s0", [0, 100, 200], [0.0, 1.0, 2.0])
    write_run(tmp_path / "exp/ppo-s1", [0, 100, 200], [0.0, 3.0, 4.0])
    grid, mean, se, sd = aggregate(
        [
            (np.array([0, 100, 200]), np.array([0.0, 1, 2])),
            (np.array([0, 100, 200]), np.array([0.0, 3, 4])),
        ],
        points=3,
    )
    assert mean.tolist() == [0.0, 2.0, 3.0]
    assert sd[-1] == pytest.approx(np.std([2, 4], ddof=1)) and se[-1] == pytest.approx(
        sd[-1] / np.sqrt(2)
    )
    out = tmp_path / "c.png"
    summary = plot_runs([tmp_path / "exp/ppo-s0", tmp_path / "exp/ppo-s1"], out)
    assert out.stat().st_size > 1000
    assert summary == {"exp/ppo": {"mean": 3.0, "n": 2, "se": pytest.approx(1.0)}}


def test_eval_reports_the_saved_policy_on_the_true_metric(tmp_path):
    from metricwrap.loader import load_spec_text
    from metricwrap.train import train

    spec = load_spec_text(
        SPEC.format(extra="sum(reward)") + "train:\n  method: ppo\n  total_steps: 600\n"
        "  eval_every: 600\n  eval_sets: 1\nagent:\n  params: {num_steps: 200}\n"
    )
    run = train(spec, seed=0, run_dir=tmp_path / "run", progress=False).run_dir
    proc = run_cli("eval", str(run), "--sets", "2")
    assert proc.returncode == 0, proc.stderr
    out = " ".join(proc.stdout.split())
    assert "metric ρ =" in out and "s.e. over 2 sets" in out and "mean ret =" in out
    assert run_cli("eval", str(tmp_path)).returncode == 2  # not a run directory: one line, exit 2


def test_check_prints_a_catalog_metric_expressions():
    proc = run_cli("check", "specs/tiny.yaml", "--episodes", "1")
    assert proc.returncode == 0, proc.stderr
    assert "components: {ret: 'discounted_sum(reward, gamma)'}" in proc.stdout
    assert "components: {}" not in proc.stdout
