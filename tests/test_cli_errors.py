"""The command line's error path: usage errors and user errors are one message and exit
status 2, never a traceback, and the path imports nothing an install may lack (click)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Run the CLI with `click` made unimportable, as on an install whose typer vendors it: one
# process runs every case (an import of torch per case would cost seconds each).
NO_CLICK = """
import contextlib, io, json, sys
sys.modules["click"] = None
from metricwrap.cli import main
results = []
for argv in json.loads(sys.argv[1]):
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(argv)
        except SystemExit as ex:
            code = ex.code
    results.append({"code": code, "out": out.getvalue(), "err": err.getvalue()})
print(json.dumps(results))
"""


def run_all(cases):
    out = subprocess.run(
        [sys.executable, "-c", NO_CLICK, json.dumps(cases)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr  # no traceback escaped main()
    return json.loads(out.stdout.splitlines()[-1])


def typer_needs_click() -> bool:
    out = subprocess.run(
        [sys.executable, "-c", "import sys, typer; print('click' in sys.modules)"],
        capture_output=True,
        text=True,
    )
    return out.stdout.strip() == "True"


USAGE = [
    (["check"], "Missing argument 'SPEC'"),
    (["check", "--bogus", "specs/hopper.yaml"], "No such option: --bogus"),
    (["train"], "Missing argument 'SPEC'"),
    (["bogus"], "No such command 'bogus'"),
    (["check", "specs/hopper.yaml", "--episodes", "x"], "Invalid value for '--episodes'"),
    ([], "Usage"),  # no arguments: the help, exit 2
]


@pytest.mark.skipif(
    typer_needs_click(), reason="this typer imports click itself; the no-click path is moot"
)
def test_usage_and_user_errors_without_click(tmp_path):
    utf16 = tmp_path / "s.yaml"
    utf16.write_bytes("env: {id: CartPole-v1}\n".encode("utf-16"))
    results = run_all([argv for argv, _ in USAGE] + [["check", str(utf16)]])
    for (argv, message), r in zip(USAGE, results):
        text = r["out"] + r["err"]
        assert r["code"] == 2, (argv, text)
        assert "Traceback" not in text and "ModuleNotFoundError" not in text, (argv, text)
        assert message.lower() in text.lower(), (argv, text)
    last = results[-1]
    assert last["code"] == 2
    assert last["err"] == f"error: {utf16}: the spec is encoded as UTF-16; save it as UTF-8\n"


def test_read_only_run_directory_is_one_line(tmp_path):
    import os

    if os.geteuid() == 0:
        pytest.skip("root writes through read-only permissions")
    out_dir = tmp_path / "ro"
    out_dir.mkdir()
    out_dir.chmod(0o500)
    (r,) = run_all([["train", "specs/tiny.yaml", "--out", str(out_dir / "run"), "--no-progress"]])
    assert r["code"] == 2 and "Traceback" not in r["err"]
    assert r["err"].count("\n") == 1 and "Permission denied" in r["err"]


def test_disk_full_is_one_line(monkeypatch, capsys, tmp_path):
    import errno

    import metricwrap.train as train_module
    from metricwrap.cli import main

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "checkpoint.pt"))

    monkeypatch.setattr(train_module, "train", full)
    with pytest.raises(SystemExit) as ex:
        main(["train", str(ROOT / "specs/tiny.yaml"), "--out", str(tmp_path), "--no-progress"])
    assert ex.value.code == 2
    err = capsys.readouterr().err
    assert err == f"error: {tmp_path / 'checkpoint.pt'}: No space left on device\n"


def test_an_agent_param_the_env_cannot_take_is_one_message(tmp_path):
    """init_action outside Iroko's rate bounds and on CartPole's Discrete actions, an env
    argument Iroko refuses, a shared actor on Discrete actions: exit 2 and one line naming the
    field, never a traceback."""
    cases = [
        (
            ["specs/iroko.yaml", "--set", "agent.params.actor.init_action=5.0"],
            "error: agent.params.actor.init_action: 5.0 is outside the action bounds "
            "[0.001, 1]\n",
        ),
        (  # a value the env's own constructor refuses (a ValueError, not a TypeError)
            ["specs/iroko.yaml", "--set", "env.kwargs.observation=bogus"],
            "error: env.kwargs: metricwrap/Iroko-v0 rejected its kwargs: IrokoEnv: "
            "observation='bogus' is invalid: Input should be 'ports' or 'hosts'\n",
        ),
        (
            ["specs/tiny.yaml", "--set", "agent.params.actor.shared=true"],
            "error: agent.params.actor.shared needs a Box action and an observation of act_dim "
            "equal blocks (one per action dimension); this env has a Discrete action "
            "(Discrete(2)) — set actor.shared: false, or give the env a per-dimension view\n",
        ),
        (
            ["specs/tiny.yaml", "--set", "agent.params.actor.init_action=0.0"],
            "error: agent.params.actor.init_action sets a Gaussian's mean; a Discrete action "
            "space "
            "has none — remove it\n",
        ),
    ]
    for argv, message in cases:
        out = subprocess.run(
            [sys.executable, "-m", "metricwrap.cli", "train", *argv, "--steps", "500",
             "--no-progress", "--out", str(tmp_path / "run")],
            capture_output=True, text=True, cwd=ROOT,
        )  # fmt: skip
        assert out.returncode == 2, out.stderr
        assert "Traceback" not in out.stderr
        assert out.stderr.endswith(message), out.stderr


def test_a_nu_function_that_raises_is_one_located_line_naming_its_own_file_and_line(tmp_path):
    """User code's bug, not ours: check and train print the spec's line, the function, the
    error and the line of user code that raised — no traceback, exit status 2."""
    (tmp_path / "raising_nu.py").write_text(
        "import metricwrap\n\n\n@metricwrap.spec_function\ndef nu(trajectory):\n"
        "    return float(trajectory['reward'].sum()) + None\n"
    )
    spec = tmp_path / "s.yaml"
    spec.write_text(
        "code: [raising_nu]\nenv: {id: CartPole-v1, max_episode_steps: 20}\nmetric:\n"
        "  components: {ret: 'raising_nu:nu'}\n  aggregator: ret\n"
    )
    env = {"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"}
    for argv in (["check", str(spec)], ["train", str(spec), "--out", str(tmp_path / "run")]):
        out = subprocess.run([sys.executable, "-m", "metricwrap.cli", *argv], cwd=tmp_path,
                             capture_output=True, text=True, env=env, timeout=300)  # fmt: skip
        assert out.returncode == 2, out.stderr
        assert out.stderr.splitlines()[-1] == (
            f"error: {spec}:4:21: metric.components.ret: 'raising_nu:nu' raised TypeError: "
            "unsupported operand type(s) for +: 'float' and 'NoneType' at "
            f"{tmp_path / 'raising_nu.py'}:6"
        )
        assert "Traceback" not in out.stderr
    assert not (tmp_path / "run").exists()  # train refused before it made its directory
