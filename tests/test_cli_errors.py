"""The command line's error path: usage errors and user errors are one message and exit
status 2, never a traceback, and the path imports nothing an install may lack (click)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Run the CLI with `click` made unimportable, as on an install whose typer vendors it.
NO_CLICK = (
    "import sys; sys.modules['click'] = None; from metricwrap.cli import main; main(sys.argv[1:])"
)


def run(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "-c", NO_CLICK, *args], capture_output=True, text=True, cwd=cwd
    )


def typer_needs_click() -> bool:
    out = subprocess.run(
        [sys.executable, "-c", "import sys, typer; print('click' in sys.modules)"],
        capture_output=True,
        text=True,
    )
    return out.stdout.strip() == "True"


pytestmark = pytest.mark.skipif(
    typer_needs_click(), reason="this typer imports click itself; the no-click path is moot"
)


@pytest.mark.parametrize(
    "args, message",
    [
        (["check"], "Missing argument 'SPEC'"),
        (["check", "--bogus", "specs/hopper.yaml"], "No such option: --bogus"),
        (["train"], "Missing argument 'SPEC'"),
        (["bogus"], "No such command 'bogus'"),
        (["check", "specs/hopper.yaml", "--episodes", "x"], "Invalid value for '--episodes'"),
    ],
)
def test_usage_errors(args, message):
    out = run(*args)
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr and "ModuleNotFoundError" not in out.stderr
    assert message.lower() in out.stderr.lower()


def test_no_arguments_shows_help():
    out = run()
    assert out.returncode == 2 and "Traceback" not in out.stderr + out.stdout
    assert "check" in out.stdout + out.stderr


def test_user_error_without_click(tmp_path):
    (tmp_path / "s.yaml").write_bytes(b"\xff\xfe e\x00n\x00v\x00")
    out = run("check", str(tmp_path / "s.yaml"))
    assert out.returncode == 2
    assert (
        out.stderr.strip()
        == f"error: {tmp_path / 's.yaml'}: the spec is encoded as UTF-16; save it as UTF-8"
    )


def test_read_only_run_directory_is_one_line(tmp_path):
    import os

    if os.geteuid() == 0:
        pytest.skip("root writes through read-only permissions")
    out_dir = tmp_path / "ro"
    out_dir.mkdir()
    out_dir.chmod(0o500)
    out = run("train", "specs/tiny.yaml", "--out", str(out_dir / "run"), "--no-progress")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.count("\n") == 1 and "Permission denied" in out.stderr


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
