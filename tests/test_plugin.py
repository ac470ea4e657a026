"""A third-party agent backend, installed as a real distribution, trains through the CLI.

tests/plugin_pkg is a plugin package (a pyproject.toml declaring an entry point in the group
``metricwrap.agents``); pip installs it, without network or dependencies, into a temporary
target directory, and a subprocess with that directory on PYTHONPATH finds it by name.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PLUGIN = Path(__file__).parent / "plugin_pkg"

SPEC = """
env: {id: CartPole-v1, max_episode_steps: 50}
metric: {catalog: standard_rl, params: {gamma: 0.99}, set_size: 2}
agent:
  backend: ppo
  params: {num_steps: 64, hidden_sizes: [8], update_epochs: 1, minibatch_size: 32}
train: {method: ppo, eval_every: 128, eval_sets: 1, torch_threads: 1}
"""


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The plugin installed into a fresh directory (its source copied: pip builds in place)."""
    root = tmp_path_factory.mktemp("plugin")
    shutil.copytree(PLUGIN, root / "src", ignore=shutil.ignore_patterns("__pycache__"))
    target = root / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "--quiet",
            "--target",
            str(target),
            str(root / "src"),
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    (dist,) = target.glob("toy_plugin-*.dist-info")
    assert "toy_ppo = toy_plugin:BACKEND" in (dist / "entry_points.txt").read_text()
    return target


def metricwrap(site: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(site), *filter(None, [os.environ.get("PYTHONPATH")])]),
    }
    return subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_installed_plugin_backend_trains_by_name(site, tmp_path):
    (tmp_path / "tiny.yaml").write_text(SPEC)
    run = tmp_path / "run"
    done = metricwrap(
        site,
        "train",
        "tiny.yaml",
        "--set",
        "agent.backend=toy_ppo",
        "--steps",
        "256",
        "--out",
        str(run),
        "--no-progress",
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    with open(run / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 2  # the initial evaluation and at least one training iteration
    assert int(rows[-1]["env_steps"]) >= 256
    assert float(rows[-1]["metric"]) > 0  # CartPole's discounted return is positive
    assert "backend: toy_ppo" in (run / "spec.yaml").read_text()  # the run used the plugin
    # the plugin's own stat reaches metrics.csv as a column of its own, one value per iteration
    assert [r["toy/learn_calls"] for r in rows] == [""] + [f"{k}.0" for k in range(1, len(rows))]


def test_unknown_backend_is_one_line_listing_the_known_ones(site, tmp_path):
    (tmp_path / "tiny.yaml").write_text(SPEC)
    done = metricwrap(
        site,
        "train",
        "tiny.yaml",
        "--set",
        "agent.backend=nope",
        "--steps",
        "64",
        "--out",
        str(tmp_path / "run"),
        "--no-progress",
        cwd=tmp_path,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "unknown agent backend 'nope'" in lines[0] and "agent.backend" in lines[0]
    known = lines[0].split("known backends:")[1]
    assert "ppo" in known and "toy_ppo" in known  # the installed plugin is listed by name
    assert not (tmp_path / "run").exists()
