"""The trust rule (metricwrap.trust): a spec runs only code written to be called by a spec,
from modules it declares in `code:`, never the standard library — and nothing is imported
before the rule is checked."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from metricwrap.errors import ExprError, SpecError
from metricwrap.loader import load_spec_text
from metricwrap.metrics import Metric
from metricwrap.spec import MetricSpec
from metricwrap.trust import report

BASE = """\
env: {id: CartPole-v1}
metric:
  components:
    ret: "sum(reward)"
  aggregator: "ret"
"""

# A module on the path whose import leaves a trace: its import is code execution.
HOSTILE = """\
import os
import metricwrap
open(os.environ["TRACE_FILE"], "a").write("imported\\n")

def plain(trajectory):
    return 1.0

@metricwrap.spec_function
def steps(trajectory):
    return float(len(trajectory["reward"]))
"""


@pytest.fixture
def hostile(tmp_path, monkeypatch):
    """A module `hostile_mod` on sys.path; returns the file its import writes to."""
    (tmp_path / "hostile_mod.py").write_text(HOSTILE)
    trace = tmp_path / "trace.txt"
    monkeypatch.setenv("TRACE_FILE", str(trace))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "hostile_mod", raising=False)
    return trace


def spec_error(text: str) -> SpecError:
    with pytest.raises(SpecError) as err:
        load_spec_text(textwrap.dedent(text), "s.yaml")
    return err.value


def with_component(ref: str, code: str = "") -> str:
    return code + BASE.replace('"sum(reward)"', f'"{ref}"')


@pytest.mark.parametrize(
    "ref",
    [
        "subprocess:run",
        "subprocess:Popen",
        "subprocess:getoutput",
        "pty:spawn",
        "code:interact",
        "builtins:id",
        "builtins:exec",
        "os:system",
        "importlib:import_module",
        "this:s",
    ],
)
def test_standard_library_is_never_callable(ref):
    err = spec_error(with_component(ref))
    assert (err.line, err.col, err.path) == (4, 10, "metric.components.ret")
    assert "standard-library module" in err.message
    # declaring it does not help: the declaration itself is refused
    err = spec_error(with_component(ref, f"code: [{ref.split(':')[0]}]\n"))
    assert (err.line, err.path) == (1, "code.0") and "standard-library" in err.message


def test_standard_library_refused_even_from_python():
    with pytest.raises(ExprError, match="standard-library"):
        Metric(MetricSpec(components={"r": "subprocess:run"}, aggregator="r"))


def test_undeclared_module_is_refused_before_it_is_imported(hostile):
    err = spec_error(with_component("hostile_mod:steps"))
    assert err.path == "metric.components.ret" and "not declared" in err.message
    assert "code: [hostile_mod]" in err.message  # the fix
    assert not hostile.exists() and "hostile_mod" not in sys.modules


def test_unmarked_callable_of_a_declared_module_is_refused(hostile):
    err = spec_error(with_component("hostile_mod:plain", "code: [hostile_mod]\n"))
    assert err.path == "metric.components.ret"
    assert "not marked as callable from a spec" in err.message
    assert "@metricwrap.spec_function" in err.message


def test_marked_function_of_a_declared_module_runs(hostile):
    spec = load_spec_text(with_component("hostile_mod:steps", "code: [hostile_mod]\n"), "s.yaml")
    assert hostile.read_text() == "imported\n"
    metric = Metric(spec.metric)
    assert metric.nu({"reward": np.ones(7)}).tolist() == [7.0]
    assert report(spec) == [
        "code: hostile_mod (declared)",
        "metric.components.ret: hostile_mod:steps",
    ]


@pytest.mark.parametrize("env_id", ["this:Foo-v0", "os:system", "code:Foo-v0"])
def test_env_id_module_form_follows_the_rule_stdlib(env_id, capfd):
    err = spec_error(BASE.replace("CartPole-v1", f'"{env_id}"'))
    assert err.path == "env.id" and "standard-library" in err.message
    assert "Beautiful is better than ugly" not in capfd.readouterr().out  # `this` not imported


def test_env_id_module_form_undeclared(hostile):
    err = spec_error(BASE.replace("CartPole-v1", '"hostile_mod:Evil-v0"'))
    assert (err.line, err.path) == (1, "env.id") and "not declared" in err.message
    assert not hostile.exists()


def test_backend_reference_undeclared(hostile):
    err = spec_error(BASE + "agent: {backend: 'hostile_mod:BACKEND'}\n")
    assert (err.line, err.path) == (6, "agent.backend") and "not declared" in err.message
    assert not hostile.exists()


@pytest.mark.parametrize(
    "ref, why",
    [
        ("ｓｕｂｐｒｏｃｅｓｓ:run", "not a module name"),  # fullwidth look-alike
        ("sub process:run", None),  # not a reference at all: an expression (syntax error)
        ("..evil:run", "not a module name"),
    ],
)
def test_odd_module_names(ref, why):
    err = spec_error(with_component(ref))
    assert err.path == "metric.components.ret"
    if why:
        assert why in err.message


def test_code_entries_must_be_module_names():
    err = spec_error("code: ['my pkg']\n" + BASE)
    assert err.path == "code" and "module name" in err.message


def test_check_prints_what_code_runs(hostile, tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(with_component("hostile_mod:steps", "code: [hostile_mod]\n"))
    out = subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", "check", str(path), "--episodes", "1"],
        capture_output=True,
        text=True,
        env={**__import__("os").environ, "PYTHONPATH": str(tmp_path)},
    )
    assert out.returncode == 0, out.stderr
    assert "this spec runs code from:\n  code: hostile_mod (declared)\n" in out.stdout
    assert "  metric.components.ret: hostile_mod:steps\n" in out.stdout
    path.write_text(BASE)
    out = subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", "check", str(path), "--episodes", "1"],
        capture_output=True,
        text=True,
    )
    assert "this spec runs no code of its own (expressions only)" in out.stdout
