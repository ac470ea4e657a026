"""metricwrap sweep / tune: grid × seeds on Ray Tune, an Optuna search, kill and resume, a
failing configuration, and located errors in a search-space file.

The Ray tests share one local Ray (2 CPUs, no dashboard) started once for the module; the
kill-and-resume test's subprocess joins it by address. Without the ``sweep`` extra they skip.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from metricwrap.cli import main
from metricwrap.errors import SpecError, UserError
from metricwrap.loader import load_spec
from metricwrap.sweep.grid import configurations, parse_grid_override
from metricwrap.sweep.space import check_against_spec, load_space, load_space_text, spec_point

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "specs" / "tiny.yaml"
SPACE = ROOT / "specs" / "spaces" / "tiny_space.yaml"
LR = "agent.params.learning_rate"


# A ν that kills its worker process once, at its 9th call (after a few checkpoints).
CRASHING_NU = """
import os
import numpy as np
import metricwrap

HERE = os.path.dirname(__file__)


@metricwrap.spec_function
def nu(trajectory):
    count = os.path.join(HERE, "calls")
    n = int(open(count).read()) if os.path.exists(count) else 0
    open(count, "w").write(str(n + 1))
    if n == 8 and not os.path.exists(os.path.join(HERE, "crashed")):
        open(os.path.join(HERE, "crashed"), "w").close()
        os._exit(1)
    return float(np.sum(trajectory["reward"]))
"""


@pytest.fixture(scope="module")
def user_code(tmp_path_factory):
    """A folder on the Python path of this process and of every Ray worker."""
    path = tmp_path_factory.mktemp("user_code")
    (path / "crashing_nu.py").write_text(CRASHING_NU)
    sys.path.insert(0, str(path))
    yield path
    sys.path.remove(str(path))


@pytest.fixture(scope="module")
def ray_address(user_code):
    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.tune")
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        logging_level=logging.WARNING,
        log_to_driver=False,
        _node_ip_address="127.0.0.1",
        runtime_env={"env_vars": {"PYTHONPATH": str(user_code)}},
    )
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


def _cli(*args: str) -> None:
    try:
        main(list(args))
    except SystemExit as ex:
        assert ex.code in (0, None), f"metricwrap {' '.join(args)} exited with {ex.code}"


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


# ---- without Ray ---------------------------------------------------------------------------


def test_grid_values_are_a_yaml_list():
    assert parse_grid_override("a.b=0.001,3e-4") == ("a.b", [0.001, 0.0003])
    assert parse_grid_override("h=[64,64],[32]") == ("h", [[64, 64], [32]])
    labels = [c.label for c in configurations({"h": [[64, 64], [32]], "x": ["tanh"]})]
    assert labels == ["h=_64,64_", "h=_32_"]


def test_space_errors_are_located(tmp_path):
    text = (
        "params:\n"
        "  agent.params.learning_rate: {type: loguniform, low: 1.0e-2, high: 1.0e-4}\n"
        "  agent.params.clip_coef:\n"
        "    type: uniform\n"
        "    low: 0.1\n"
        "    hihg: 0.3\n"
    )
    with pytest.raises(SpecError) as err:
        load_space_text(text.replace("hihg", "high"), "s.yaml")
    assert str(err.value) == (
        "s.yaml:2:69: params.agent.params.learning_rate.high: high must be greater than low (0.01)"
    )
    with pytest.raises(SpecError) as err:  # a misspelt key is named before the missing one
        load_space_text(text, "s.yaml")
    assert str(err.value).startswith(
        "s.yaml:6:5: params.agent.params.clip_coef.hihg: unknown "
        "field 'hihg' (expected one of: type, low, high)"
    )
    with pytest.raises(SpecError) as err:
        load_space_text("params:\n  x: {type: logunifrom, low: 1, high: 2}\n", "s.yaml")
    assert str(err.value).startswith("s.yaml:2:13: params.x.type: type must be one of:")
    # a bound the spec rejects is located at that bound, in the space file
    bad = tmp_path / "bad.yaml"
    bad.write_text("params:\n  agent.params.learning_rate: {type: uniform, low: -0.1, high: 0.2}\n")
    with pytest.raises(SpecError) as err:
        check_against_spec(load_space(bad), TINY.read_text(), str(TINY))
    assert str(err.value).startswith(
        f"{bad}:2:52: params.agent.params.learning_rate.low: "
        "agent.params.learning_rate=-0.1 is rejected by the spec:"
    )
    assert "greater than 0" in str(err.value)
    check_against_spec(load_space(SPACE), TINY.read_text(), str(TINY))  # the shipped one is fine


def test_the_spec_own_point_in_its_space():
    space = load_space_text(
        "params:\n"
        "  agent.params.learning_rate: {type: loguniform, low: 1.0e-4, high: 1.0e-3}\n"
        "  agent.params.update_epochs: {type: int, low: 1, high: 9, step: 2}\n"
        "  agent.params.gae_lambda: {type: categorical, choices: [0.9, 0.95]}\n"
        "  train.total_steps: {type: int, low: 512, high: 4096}\n",
        "s.yaml",
    )
    text = TINY.read_text()
    point, why = spec_point(space, text, str(TINY))
    assert point is None and why == (
        "agent.params.update_epochs = 2 is outside the space (int from 1 to 9 in steps of 2)"
    )
    point, why = spec_point(space, text, str(TINY), {"agent.params.update_epochs": 3})
    # gae_lambda is not in the spec: its value is the backend's default, 0.95
    assert why == "" and point == {
        LR: 0.0003,
        "agent.params.update_epochs": 3,
        "agent.params.gae_lambda": 0.95,
        "train.total_steps": 1024,
    }
    point, why = spec_point(space, text, str(TINY), {"agent.params.update_epochs": 3, LR: 3e-3})
    assert (
        point is None
        and why == f"{LR} = 0.003 is outside the space (loguniform from 0.0001 to 0.001)"
    )
    omega = load_space_text(
        "params:\n  env.kwargs.omega: {type: categorical, choices: [0.5, 1.0]}\n", "o.yaml"
    )
    iroko = ROOT / "specs" / "iroko.yaml"  # leaves ω to the env
    assert spec_point(omega, iroko.read_text(), str(iroko)) == (
        None,
        "env.kwargs.omega is not set in the spec, and its default is the env's: set it in the "
        "spec or with --set to start the search there",
    )
    point, _ = spec_point(omega, iroko.read_text(), str(iroko), {"env.kwargs.omega": 1.0})
    assert point == {"env.kwargs.omega": 1.0}
    flags = load_space_text("params:\n  x: {type: categorical, choices: [1, 0.5]}\n", "f.yaml")
    assert flags.params["x"].contains(1.0) and not flags.params["x"].contains(True)
    assert not flags.params["x"].contains(None)


# every shipped search space, with the spec and fixed overrides its header's command names
SHIPPED_SPACES = {
    "tiny_space.yaml": [("tiny.yaml", {})],
    "iroko_space.yaml": [("iroko_exact.yaml", {})],
    "iroko_engineered_space.yaml": [("iroko_exact.yaml", {"train.method": "ppo"})],
    "driving_space.yaml": [("driving.yaml", {}), ("driving_rg2.yaml", {})],
    "iroko_shared_space.yaml": [("iroko_shared.yaml", {})],
    "iroko_shared_engineered_space.yaml": [("iroko_shared.yaml", {"train.method": "ppo"})],
}


def test_every_shipped_space_is_accepted_by_its_spec():
    assert sorted(SHIPPED_SPACES) == sorted(p.name for p in SPACE.parent.glob("*.yaml"))
    for space, specs in SHIPPED_SPACES.items():
        for spec, fixed in specs:
            spec_file = ROOT / "specs" / spec
            text = (SPACE.parent / space).read_text()
            assert f"specs/{spec}" in text  # the header's command names this spec
            with warnings.catch_warnings():  # a probe (lr 1e-3 > the critic's) warns nothing
                warnings.simplefilter("error")
                check_against_spec(
                    load_space(SPACE.parent / space), spec_file.read_text(), str(spec_file), fixed
                )


def test_missing_extra_is_one_line(monkeypatch, capsys):
    for name in ("ray", "ray.tune", "optuna"):
        monkeypatch.setitem(sys.modules, name, None)
    for command in (["sweep", str(TINY)], ["tune", str(TINY), "--space", str(SPACE)]):
        with pytest.raises(SystemExit) as ex:
            main(command)
        assert ex.value.code == 2
        assert "pip install 'metricwrap[sweep]'" in capsys.readouterr().err


def _finished_trial(run: Path, overrides: dict) -> None:
    from metricwrap.sweep.summary import DONE, TrialOutcome
    from metricwrap.train.rundir import RunDir

    RunDir(run).write_spec(load_spec(TINY, overrides), seed=0)
    TrialOutcome("base", 0, str(run), DONE, overrides, final=1.0).save()


def test_resume_refuses_trials_run_with_other_overrides(tmp_path, capsys):
    from metricwrap.sweep.summary import TrialOutcome

    out = tmp_path / "sweep"
    run = out / "base" / "seed0"
    _finished_trial(run, {"train.total_steps": 100})
    with pytest.raises(SystemExit) as ex:
        main(["sweep", str(TINY), "--seeds", "1", "--out", str(out), "--resume",
              "--set", "train.total_steps=200"])  # fmt: skip
    assert ex.value.code == 2
    err = " ".join(capsys.readouterr().err.split())
    assert "train.total_steps=100" in err and "train.total_steps=200" in err
    assert "(train.total_steps differ: train.total_steps: 100 → 200)" in err
    assert "another --out" in err
    assert TrialOutcome.load(run).final == 1.0  # the finished trial is untouched


def test_an_outcome_is_where_it_was_read(tmp_path):
    """A sweep folder moved or cloned elsewhere keeps its trials: the recorded run_dir (the path
    the trial was written at) gives way to the folder the outcome is read from."""
    import shutil

    from metricwrap.sweep.summary import TrialOutcome

    _finished_trial(tmp_path / "old" / "base" / "seed0", {})
    shutil.move(tmp_path / "old", tmp_path / "new")
    moved = tmp_path / "new" / "base" / "seed0"
    recorded = json.loads((moved / "outcome.json").read_text())
    assert recorded["run_dir"] == str(tmp_path / "old" / "base" / "seed0")
    outcome = TrialOutcome.load(moved)
    assert outcome.run_dir == str(moved) and outcome.final == 1.0 and outcome.status == "done"
    assert TrialOutcome.load(tmp_path / "old" / "base" / "seed0") is None


def test_resume_accepts_an_explicit_default(tmp_path):
    """--set of the value the trial already ran with (here the spec's own) is the same trial."""
    from metricwrap.sweep.commands import _check_same_trials
    from metricwrap.sweep.grid import expand_grid

    out = tmp_path / "sweep"
    steps = load_spec(TINY).train.total_steps
    _finished_trial(out / "base" / "seed0", {})

    def trials_and_specs(n):
        trials = expand_grid({"train.total_steps": [n]}, range(1), out)
        return trials, {"base": load_spec(TINY, {"train.total_steps": n})}

    _check_same_trials(*trials_and_specs(steps))  # no error
    with pytest.raises(Exception, match="train.total_steps differ"):
        _check_same_trials(*trials_and_specs(steps + 1))


def test_resume_refuses_trials_run_under_other_defaults_or_an_edited_spec(tmp_path):
    """Settings no --set names count too: a value the spec file no longer holds, and a field
    the finished run's spec lacks (an older metricwrap, before the field existed), which reads
    as what the code did then (ABSENT_MEANS) or, for a field not listed there, as a difference."""
    from ruamel.yaml import YAML

    from metricwrap.sweep.commands import _check_same_trials
    from metricwrap.sweep.grid import expand_grid

    out = tmp_path / "sweep"
    run = out / "base" / "seed0"
    trials, specs = expand_grid({}, range(1), out), {"base": load_spec(TINY)}
    yaml = YAML(typ="safe")

    def finished_without(*keys):
        _finished_trial(run, {})
        doc = yaml.load((run / "spec.yaml").read_text())
        for key in keys:
            section, field = key.split(".")
            del doc[section][field]
        with open(run / "spec.yaml", "w") as fh:
            yaml.dump(doc, fh)

    finished_without()
    _check_same_trials(trials, specs)  # the same settings: resumable
    finished_without("reward.fit_loss")  # absent meant the paper's loss, today's default
    _check_same_trials(trials, specs)

    assert load_spec(TINY).reward.decompose == "auto"
    finished_without("reward.decompose")  # absent meant the reward learned: not auto
    with pytest.raises(UserError) as err:
        _check_same_trials(trials, specs)
    assert '(reward.decompose differ: reward.decompose: "learned" → "auto")' in str(err.value)
    assert "another --out" in str(err.value)

    finished_without("train.eval_sets")  # not a field added later: what it meant is unknown
    with pytest.raises(UserError, match=r"train.eval_sets: \(absent\) → 1"):
        _check_same_trials(trials, specs)

    _finished_trial(run, {})
    edited = {"base": load_spec(TINY, {"reward.learning_rate": 0.5})}
    with pytest.raises(UserError, match=r"reward.learning_rate: [0-9.e-]+ → 0.5"):
        _check_same_trials(trials, edited)

    for broken in ("reward: [unclosed\n", "just a string\n"):  # a hand edit, a bad copy
        (run / "spec.yaml").write_text(broken)
        with pytest.raises(UserError, match=r"seed0/spec\.yaml (is unreadable|does not hold)"):
            _check_same_trials(trials, specs)


def test_a_trial_that_resolves_otherwise_than_the_driver_fails_before_training(tmp_path):
    """The accident this guards against: a sweep ran while a commit changed a default in the
    editable install, and its later seeds trained another method. The trial resolves the spec
    again where it runs and compares with the driver's resolution."""
    from metricwrap.sweep.grid import Trial
    from metricwrap.sweep.ray_runner import run_trial
    from metricwrap.sweep.summary import DONE, FAILED
    from metricwrap.train.rundir import resolved

    overrides = {"train.total_steps": 200, "train.eval_every": 100}
    spec = load_spec(TINY, overrides)
    trial = Trial("base", overrides, 0, str(tmp_path / "drift"))
    driver = resolved(spec, 0)
    driver["reward"]["decompose"] = "learned"  # what an older metricwrap resolved
    outcome = run_trial(trial, TINY.read_text(), str(TINY), expected=driver)
    assert outcome.status == FAILED
    assert "reward.decompose: 'learned' → 'auto'" in outcome.error
    assert "changed under the running sweep" in outcome.error
    assert not (tmp_path / "drift" / "metrics.csv").exists()  # nothing trained

    same = Trial("base", overrides, 1, str(tmp_path / "same"))
    outcome = run_trial(same, TINY.read_text(), str(TINY), expected=resolved(spec, 0))
    assert outcome.status == DONE and outcome.env_steps >= 200  # the seed is each trial's own


# ---- on Ray --------------------------------------------------------------------------------


def test_sweep_two_configurations_two_seeds(ray_address, tmp_path):
    out = tmp_path / "sweep"
    _cli("sweep", str(TINY), "--seeds", "2", "--set", f"{LR}=0.001,0.0003", "--out", str(out))
    rows = _summary(out)["configurations"]
    assert [r["label"] for r in rows] == [f"{LR}=0.001", f"{LR}=0.0003"]
    for r in rows:
        assert r["n"] == 2 and r["failed"] == 0
        assert math.isfinite(r["mean"]) and math.isfinite(r["se"])
        for seed in (0, 1):
            assert (out / r["label"] / f"seed{seed}" / "metrics.csv").exists()
    csv_lines = (out / "summary.csv").read_text().splitlines()
    assert len(csv_lines) == 3 and csv_lines[0].startswith("label,n,mean,se")
    assert (out / "curves.png").stat().st_size > 0


def test_failing_configuration_is_reported(ray_address, tmp_path, monkeypatch):
    out = tmp_path / "sweep"
    monkeypatch.chdir(tmp_path)  # a relative --out: Ray runs trials in their own working dirs
    _cli("sweep", str(TINY), "--seeds", "1", "--set", f"{LR}=0.001,-1", "--out", "sweep")
    good, bad = _summary(out)["configurations"]
    assert (out / good["label"] / "seed0" / "metrics.csv").exists()
    assert good["n"] == 1 and good["failed"] == 0 and math.isfinite(good["mean"])
    assert bad["n"] == 0 and bad["failed"] == 1 and bad["mean"] is None
    assert "tiny.yaml" in bad["errors"][0] and "learning_rate" in bad["errors"][0]
    assert "greater than 0" in (out / "summary.csv").read_text()


def test_kill_and_resume(ray_address, tmp_path):
    out = tmp_path / "sweep"
    args = [
        "sweep",
        str(TINY),
        "--seeds",
        "2",
        "--set",
        f"{LR}=0.001,0.0003",
        "--out",
        str(out),
        "--max-concurrent",
        "1",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "metricwrap.cli", *args, "--address", ray_address],
        cwd=ROOT,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 120
    while not list(out.glob("*/seed*/outcome.json")):
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "no trial finished"
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = {
        p.parent: (p.read_text(), (p.parent / "metrics.csv").stat().st_mtime_ns)
        for p in out.glob("*/seed*/outcome.json")
    }
    assert 1 <= len(finished) < 4

    _cli(*args, "--resume")
    rows = _summary(out)["configurations"]
    assert [r["n"] for r in rows] == [2, 2]
    assert len(list(out.glob("*/seed*/policy.pt"))) == 4
    for run, (outcome, mtime) in finished.items():
        assert (run / "outcome.json").read_text() == outcome
        assert (run / "metrics.csv").stat().st_mtime_ns == mtime
        log = (run / "log.txt").read_text()
        assert log.count("start:") == 1 and "resumed" not in log


def test_a_moved_sweep_resumes_and_summarises(ray_address, tmp_path):
    """A finished sweep moved to another folder (a clone of a repository that commits its runs)
    resumes there: nothing is trained again and the summary reads every trial where it now is
    (the trials' outcome.json name the old path; this stopped with KeyError: 'base')."""
    import shutil

    old, new = tmp_path / "old", tmp_path / "new"
    args = ["sweep", str(TINY), "--seeds", "1", "--max-concurrent", "1"]
    _cli(*args, "--out", str(old))
    outcome = (old / "base" / "seed0" / "outcome.json").read_text()
    shutil.move(old, new)
    (new / "summary.json").unlink()
    _cli(*args, "--out", str(new), "--resume")
    (row,) = _summary(new)["configurations"]
    assert row["n"] == 1 and row["failed"] == 0 and math.isfinite(row["mean"])
    assert (new / "base" / "seed0" / "outcome.json").read_text() == outcome  # untouched
    log = (new / "base" / "seed0" / "log.txt").read_text()
    assert log.count("start:") == 1 and "resumed" not in log


def test_crashed_trial_is_retried_from_its_checkpoint(ray_address, user_code, tmp_path):
    spec = tmp_path / "crashing.yaml"
    spec.write_text(
        ("code: [crashing_nu]\n" + TINY.read_text())
        .replace(
            "  catalog: standard_rl\n  params: {gamma: 0.99}\n",
            "  components: {ret: 'crashing_nu:nu'}\n  aggregator: ret\n",
        )
        .replace("total_steps: 1024", "total_steps: 2048")
    )
    out = tmp_path / "sweep"
    _cli("sweep", str(spec), "--seeds", "1", "--out", str(out))
    assert (user_code / "crashed").exists()  # the worker did die
    (row,) = _summary(out)["configurations"]
    assert row["n"] == 1 and row["failed"] == 0
    log = (out / "base" / "seed0" / "log.txt").read_text()
    assert log.count("start:") == 1 and log.count("resumed at iteration") == 1
    iterations = [
        line.split(",")[0]
        for line in (out / "base" / "seed0" / "metrics.csv").read_text().splitlines()[1:]
    ]
    assert iterations == [str(i) for i in range(9)]  # no iteration lost or repeated


def test_optuna_search_writes_best_spec(ray_address, tmp_path):
    import optuna

    out = tmp_path / "tune"
    _cli("tune", str(TINY), "--space", str(SPACE), "--trials", "3", "--out", str(out))
    study = optuna.load_study(study_name="metricwrap", storage=f"sqlite:///{out / 'optuna.db'}")
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(study.trials) == 3 and len(complete) == 3
    # the first trial is the spec's own settings; TPE proposes the others
    assert study.trials[0].params == {
        LR: 0.0003,
        "agent.params.clip_coef": 0.2,
        "agent.params.update_epochs": 2,
        "agent.params.activation": "tanh",
    }
    assert study.trials[0].user_attrs == {"origin": "spec"}
    assert study.trials[1].params != study.trials[0].params
    best = load_spec(out / "best.yaml")
    for path, value in study.best_trial.params.items():
        assert best.agent.params[path.split(".")[-1]] == value
    assert len(_summary(out)["configurations"]) == 3
    # a rerun with the same --trials finds the study complete and runs nothing
    _cli("tune", str(TINY), "--space", str(SPACE), "--trials", "3", "--out", str(out))
    assert (
        len(
            optuna.load_study(
                study_name="metricwrap", storage=f"sqlite:///{out / 'optuna.db'}"
            ).trials
        )
        == 3
    )


def _rows(run: Path) -> list[dict]:
    import csv

    with open(run / "metrics.csv") as fh:
        return [
            {k: v for k, v in r.items() if k not in ("wall_time", "fps") and "time/" not in k}
            for r in csv.DictReader(fh)
        ]


def _signal_when_running(args: list[str], address: str, run: Path, sig: int):
    """``metricwrap ARGS`` in its own process group, sent ``sig`` once ``run`` has written
    five rows; the process and what it printed."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "metricwrap.cli", *args, "--address", address],
        cwd=ROOT,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not ((run / "metrics.csv").exists() and len(_rows(run)) > 4):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{run} did not start"
        time.sleep(0.05)
    os.killpg(proc.pid, sig)
    stdout, stderr = proc.communicate(timeout=120)
    return proc, stdout, stderr


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signalled_sweep_stops_its_trials_at_a_checkpoint_and_resumes_them_exactly(
    ray_address, tmp_path, sig
):
    """The driver's first signal (a scheduler's SIGTERM, Ctrl-C's SIGINT to the process group)
    stops the running trial after its iteration's checkpoint and starts no other; the exit
    status is 128 + signal; ``--resume`` continues both trials to the numbers of an
    uninterrupted run, bit for bit."""
    from metricwrap.loader import load_plan
    from metricwrap.train import checkpoint, train

    out = tmp_path / "sweep"
    args = ["sweep", str(TINY), "--seeds", "2", "--set", "train.total_steps=12000",
            "--out", str(out), "--max-concurrent", "1"]  # fmt: skip
    first = out / "base" / "seed0"
    proc, stdout, stderr = _signal_when_running(args, ray_address, first, sig)
    name = signal.Signals(sig).name
    assert proc.returncode == 128 + sig, stdout + stderr
    assert f"stopped by {name}: 2 trials did not finish" in " ".join(stdout.split())
    assert "--resume" in stdout and "Traceback" not in stderr
    state = checkpoint.load(first / "checkpoint.pt")
    assert state["iteration"] == int(_rows(first)[-1]["iteration"])  # nothing trained is lost
    assert f"stopped: stopped by {name} at iteration" in (first / "log.txt").read_text()
    assert not (out / "base" / "seed1" / "metrics.csv").exists()  # not started once stopping
    assert not (out / ".stop").exists()
    (row,) = _summary(out)["configurations"]
    assert (row["n"], row["failed"], row["unfinished"]) == (0, 0, 2)

    _cli(*args, "--resume")
    (row,) = _summary(out)["configurations"]
    assert (row["n"], row["failed"], row["unfinished"]) == (2, 0, 0)
    log = (first / "log.txt").read_text()
    assert log.count("start:") == 1 and log.count("resumed at iteration") == 1
    plan = load_plan(TINY, {"train.total_steps": 12000})
    whole = train(plan, seed=0, run_dir=tmp_path / "whole", progress=False)
    assert _rows(first) == _rows(whole.run_dir)  # bit for bit, wall times aside


def test_a_signalled_search_keeps_its_trial_running_and_a_rerun_resumes_it(ray_address, tmp_path):
    import optuna

    out = tmp_path / "tune"
    args = ["tune", str(TINY), "--space", str(SPACE), "--trials", "2", "--out", str(out),
            "--set", "train.total_steps=12000", "--max-concurrent", "1"]  # fmt: skip
    first = out / "trial0000" / "seed0"
    proc, stdout, stderr = _signal_when_running(args, ray_address, first, signal.SIGINT)
    assert proc.returncode == 130, stdout + stderr
    assert "stopped by SIGINT" in stdout and "Traceback" not in stderr
    study = optuna.load_study(study_name="metricwrap", storage=f"sqlite:///{out / 'optuna.db'}")
    assert [t.state.name for t in study.trials] == ["RUNNING"]  # no second trial proposed
    assert "stopped: stopped by SIGINT" in (first / "log.txt").read_text()

    _cli(*args)
    study = optuna.load_study(study_name="metricwrap", storage=f"sqlite:///{out / 'optuna.db'}")
    assert [t.state.name for t in study.trials] == ["COMPLETE", "COMPLETE"]
    assert (first / "log.txt").read_text().count("resumed at iteration") == 1
