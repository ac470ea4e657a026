"""Every user mistake in a spec gives one line with file:line:col, the field and the fix."""

import subprocess
import sys
import textwrap

import pytest

from metricwrap.errors import SpecError
from metricwrap.loader import load_spec, load_spec_text

GOOD = """\
env:
  id: CartPole-v1
metric:
  components:
    ret: "discounted_sum(reward, 0.99)"
    steps: "length()"
  aggregator: "log(ret) - 0.1 * steps"
"""


def error_of(text: str) -> SpecError:
    with pytest.raises(SpecError) as err:
        load_spec_text(textwrap.dedent(text), "specs/bad.yaml")
    return err.value


def test_good_spec_loads():
    spec = load_spec_text(GOOD, "specs/good.yaml")
    assert spec.metric.components["steps"] == "length()"
    assert spec.reward.learning_rate == 0.008  # the paper's default


def test_unknown_function_points_into_the_expression():
    text = GOOD.replace("log(ret)", "lg(ret)")
    err = error_of(text)
    # line 7, value starts at col 15 after the quote; 'lg' is the first token
    assert str(err).startswith("specs/bad.yaml:7:16: metric.aggregator: unknown function 'lg'")
    assert "did you mean 'log'" in str(err)


def test_dangerous_expression_is_rejected_with_its_column():
    text = GOOD.replace('"length()"', "\"__import__('os').system('rm -rf /')\"")
    err = error_of(text)
    assert err.line == 6 and err.col == 13
    assert "metric.components.steps" in str(err) and "dunder" in str(err)


def test_wrong_dimension():
    err = error_of(GOOD + "  dim: 3\n")
    assert str(err) == (
        "specs/bad.yaml:8:8: metric.dim: dim is 3 but the metric has 2 components (ret, steps)"
    )


def test_malformed_yaml():
    err = error_of("env:\n  id: [CartPole\nmetric: {}\n")
    assert err.file == "specs/bad.yaml" and err.line == 3
    assert "invalid YAML" in str(err)


def test_unknown_field_lists_the_expected_ones():
    err = error_of(GOOD + "reward:\n  learning_rat: 0.1\n")
    assert err.line == 9 and err.col == 3 and err.path == "reward.learning_rat"
    assert "unknown field 'learning_rat'" in str(err) and "learning_rate" in str(err)


def test_wrong_type_names_what_was_received():
    err = error_of(GOOD + "train:\n  total_steps: lots\n")
    assert (err.line, err.col, err.path) == (9, 16, "train.total_steps")
    assert "valid integer" in str(err) and "'lots'" in str(err)


def test_missing_required_field():
    err = error_of("metric:\n  catalog: standard_rl\n")
    assert "required field 'env' is missing" in str(err)


def test_concavity_required_but_not_certified():
    assert load_spec_text(GOOD + "  concave: required\n").metric.concave == "required"
    err = error_of(GOOD.replace("log(ret) - 0.1 * steps", "ret * steps") + "  concave: required\n")
    assert err.path == "metric.aggregator" and "sufficient, not necessary" in str(err)


def test_unknown_backend_param_is_located():
    err = error_of(GOOD + "agent:\n  params:\n    learnin_rate: 0.1\n")
    assert err.line == 10 and err.path == "agent.params.learnin_rate"
    assert "learning_rate" in str(err)


def test_overrides_apply_before_validation():
    spec = load_spec("specs/hopper.yaml", {"train.seed": 7, "outer.candidates": 0})
    assert spec.train.seed == 7 and spec.outer.candidates == 0


def test_cli_prints_one_line_and_exits_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(GOOD.replace("log(ret)", "lg(ret)"))
    proc = subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", "check", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and f"{bad}:7:16: metric.aggregator" in lines[0]
    assert "Traceback" not in proc.stderr + proc.stdout


def test_a_value_given_by_an_override_is_named_as_such_not_located_at_a_line_of_the_file():
    text = GOOD + "agent:\n  params: {learning_rate: 0.001}\ntrain:\n  method: ppo\n"
    with pytest.raises(SpecError) as err:  # a key the file lacks
        load_spec_text(text, "s.yaml", {"train.engineered_reward": "reward + (action == 2)"})
    assert str(err.value) == (
        "s.yaml: train.engineered_reward: a per-step reward must be a scalar; 'action' is a "
        "vector here: index it, action[0] (a Discrete action's integer is action[0] too) "
        "(the value given by --set train.engineered_reward, not in the file)"
    )
    with pytest.raises(SpecError) as err:  # a key the file has, its value replaced
        load_spec_text(text, "s.yaml", {"agent.params.learning_rate": -1})
    assert str(err.value).startswith("s.yaml: agent.params.learning_rate: input should be ")
    assert str(err.value).endswith("(the value given by --set agent.params.learning_rate, "
                                   "not in the file)")  # fmt: skip
    with pytest.raises(SpecError) as err:  # the same value in the file: located there
        load_spec_text(text.replace("0.001", "-1"), "s.yaml")
    assert str(err.value).startswith("s.yaml:9:27: agent.params.learning_rate: ")


def test_a_vector_field_used_whole_in_a_per_step_reward_is_located_with_its_index():
    text = GOOD + "train:\n  method: ppo\n  engineered_reward: 'reward + 0.3 * (action == 2)'\n"
    assert str(error_of(text)).startswith(
        "specs/bad.yaml:10:39: train.engineered_reward: a per-step reward must be a scalar; "
        "'action' is a vector here: index it, action[0]"
    )
    assert load_spec_text(text.replace("(action == 2)", "(action[0] == 2)"))
