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
