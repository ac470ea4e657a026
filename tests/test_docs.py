"""The authoring guide's reference is generated; its worked example passes `check`."""

import re

from metricwrap.check import run_check
from metricwrap.loader import load_spec_text
from metricwrap.reference import DOC, render


def test_reference_section_is_current():
    text = DOC.read_text()
    assert render(text) == text, (
        "docs/authoring-specs.md is stale: run python -m metricwrap.reference"
    )


def test_worked_example_checks(tmp_path):
    text = DOC.read_text()
    example = re.search(r"```yaml\n(name: pendulum_upright.*?)```", text, re.S).group(1)
    spec = load_spec_text(example, "pendulum_upright.yaml")
    report = run_check(spec, episodes=2)
    assert report.certificate.concave
    assert report.nus.shape == (2, 2) and ((0 <= report.nus) & (report.nus <= 1)).all()


def test_reference_lists_every_builtin_backend_parameter():
    from metricwrap.agents.ppo import PPOConfig
    from metricwrap.agents.rsl_rl import RslRlConfig

    text = DOC.read_text()
    for model in (PPOConfig, RslRlConfig):
        for name in model.model_fields:
            assert f"| `agent.params.{name}` |" in text, name
    assert "| `agent.params.num_steps` | `int` | `2048` | rollout steps per env per update" in text
    assert "| `agent.params.hidden_sizes` | `list[int]` | `[64, 64]` |" in text


def test_check_shows_a_catalog_metric_expressions():
    from metricwrap.check import resolved_config

    spec = load_spec_text("env: {id: CartPole-v1}\nmetric: {catalog: standard_rl}", "s.yaml")
    metric = resolved_config(spec)["metric"]
    assert metric["components"] == {"ret": "discounted_sum(reward, gamma)"}
    assert metric["aggregator"] == "ret" and metric["params"] == {"gamma": 0.99}
