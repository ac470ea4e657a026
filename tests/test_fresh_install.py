"""`pip install metricwrap` with no extras, as a user installs it: a fresh venv (torch 2.13.0
first, as `make setup` does), then the package alone. `check`, a short `train` and the error
paths must work there — CI's venv has every extra and cannot see an import of an undeclared
dependency (issue 18: the CLI's fallback handler imported click, which typer no longer brings).
"""

import shutil
import subprocess
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# importable in the test venv through the extras; none may be in the fresh one
EXTRAS = ["stable_baselines3", "ray", "optuna", "mo_gymnasium", "highway_env", "rsl_rl", "pytest"]
OFFLINE = (
    "No matching distribution",
    "Could not find a version",
    "NewConnectionError",
    "Network is unreachable",
    "Temporary failure in name resolution",
)

pytestmark = pytest.mark.slow


def _pip(python: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(python), "-m", "pip", "install", "--quiet", *args],
        capture_output=True,
        text=True,
        timeout=900,
    )


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """The bin/ folder of a venv holding torch==2.13.0 and metricwrap, nothing else."""
    base = tmp_path_factory.mktemp("fresh")
    venv.create(base / "venv", with_pip=True)
    python = base / "venv" / "bin" / "python"
    proc = _pip(python, "torch==2.13.0")
    if proc.returncode != 0:
        if any(s in proc.stderr for s in OFFLINE):
            pytest.skip(f"pip cannot reach a package index: {proc.stderr.strip()[-200:]}")
        pytest.fail(proc.stderr)
    # a copy of the source tree: building in place would leave build/ in the checkout
    src = base / "src"
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(
            ".venv", ".git", "runs", "build", "dist", "*.egg-info", "__pycache__", "bench", "tests"
        ),
    )
    proc = _pip(python, str(src))
    if proc.returncode != 0:
        if any(s in proc.stderr for s in OFFLINE):
            pytest.skip(f"pip cannot reach a package index: {proc.stderr.strip()[-200:]}")
        pytest.fail(proc.stderr)
    work = base / "work"
    work.mkdir()
    shutil.copy(ROOT / "specs" / "tiny.yaml", work / "tiny.yaml")
    return python.parent, work


def _run(bin_dir: Path, work: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(bin_dir / "metricwrap"), *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=work,
        env={"PATH": f"{bin_dir}:/usr/bin:/bin", "HOME": str(work)},
    )


def test_no_extra_is_installed(fresh):
    bin_dir, _ = fresh
    code = f"import importlib.util as u; print([m for m in {EXTRAS!r} if u.find_spec(m)])"
    out = subprocess.run([str(bin_dir / "python"), "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_check_and_a_short_train_work_without_extras(fresh):
    bin_dir, work = fresh
    proc = _run(bin_dir, work, "check", "tiny.yaml", "--episodes", "2")
    assert proc.returncode == 0, proc.stderr
    assert "ρ(mean ν) = " in proc.stdout
    proc = _run(bin_dir, work, "train", "tiny.yaml", "--steps", "512", "--out", "run")
    assert proc.returncode == 0, proc.stderr
    assert "env steps: 512" in proc.stdout
    assert (work / "run" / "policy.pt").exists() and (work / "run" / "metrics.csv").exists()


def _one_line_error(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    return lines[0]


def test_a_spec_error_is_one_line_without_extras(fresh):
    bin_dir, work = fresh
    text = (work / "tiny.yaml").read_text().replace("CartPole-v1", "CartPol-v1")
    (work / "typo.yaml").write_text(text)
    line = _one_line_error(_run(bin_dir, work, "train", "typo.yaml", "--out", "typo"))
    assert line.startswith("error: env.id: CartPol-v1:") and "CartPole" in line


def test_a_runtime_error_is_one_line_without_extras(fresh):
    # a component reading an info key the env never returns: found while training runs
    bin_dir, work = fresh
    text = (work / "tiny.yaml").read_text()
    text = text.replace(
        "  catalog: standard_rl\n  params: {gamma: 0.99}\n",
        '  components: {ret: "sum(info.missing)"}\n  aggregator: ret\n',
    )
    (work / "missing.yaml").write_text(text)
    line = _one_line_error(_run(bin_dir, work, "train", "missing.yaml", "--out", "missing"))
    assert "metric.components.ret: field 'info.missing' is not recorded" in line


def test_a_missing_extra_names_the_install_command(fresh):
    bin_dir, work = fresh
    line = _one_line_error(_run(bin_dir, work, "sweep", "tiny.yaml", "--seeds", "2"))
    assert "pip install 'metricwrap[sweep]'" in line


def test_a_driving_spec_without_its_extra_names_the_install_command(fresh):
    # the env is built by check's rollout, after the spec validated: highway-env is missing
    bin_dir, work = fresh
    shutil.copy(ROOT / "specs" / "driving.yaml", work / "driving.yaml")
    line = _one_line_error(_run(bin_dir, work, "check", "driving.yaml", "--episodes", "1"))
    assert line.startswith("error: metricwrap/DrivingLoop-v0 needs highway-env")
    assert line.endswith("pip install 'metricwrap[driving]'")
