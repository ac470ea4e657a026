"""The authoring guide's reference is generated; its worked example passes `check`."""

import re

import pytest

from metricwrap.check import run_check
from metricwrap.loader import load_plan_text, load_spec_text
from metricwrap.reference import DOC, render


def test_reference_section_is_current():
    text = DOC.read_text()
    assert render(text) == text, (
        "docs/authoring-specs.md is stale: run python -m metricwrap.reference"
    )


def test_worked_example_checks(tmp_path):
    text = DOC.read_text()
    example = re.search(r"```yaml\n(name: pendulum_upright.*?)```", text, re.S).group(1)
    report = run_check(load_plan_text(example, "pendulum_upright.yaml"), episodes=2)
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


def test_worked_example_error_line_is_what_check_prints():
    """The guide's sample error (a typo in the worked example) is the loader's message, to the
    line and column."""
    text = DOC.read_text()
    example = re.search(r"```yaml\n(name: pendulum_upright.*?)```", text, re.S).group(1)
    shown = re.search(r"\n    (pendulum_upright\.yaml:\d+:\d+: .*?)\n", text).group(1)
    typo = example.replace("1 - mean(abs", "1 - mena(abs")
    assert typo != example
    with pytest.raises(Exception) as err:
        load_spec_text(typo, "pendulum_upright.yaml")
    assert str(err.value).startswith(shown)


def test_worked_example_spec_file_is_the_guide_example():
    """specs/pendulum_upright.yaml is the guide's example (plus comments): the same spec."""
    from metricwrap.loader import load_spec

    text = DOC.read_text()
    example = re.search(r"```yaml\n(name: pendulum_upright.*?)```", text, re.S).group(1)
    guide = load_spec_text(example, "pendulum_upright.yaml")
    assert load_spec("specs/pendulum_upright.yaml").model_dump() == guide.model_dump()
    assert guide.env.max_episode_steps == 200  # so that upright's mean decomposes


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation and symbols dropped, spaces → '-'."""
    import unicodedata

    text = heading.strip().lower().replace("`", "")
    kept = (c for c in text if c in " -_" or unicodedata.category(c)[0] in "LMN")
    return "".join(kept).replace(" ", "-")


def test_relative_links_resolve():
    """Every relative link of the README, docs/ and bench/ pages names a file that exists, and
    every #anchor into a markdown file names one of its headings."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    pages = [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    pages += sorted((root / "bench").rglob("*.md"))
    broken = []
    for page in pages:
        text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+:", target):
                continue  # http:, https:, mailto:
            path, _, anchor = target.partition("#")
            file = (page.parent / path).resolve() if path else page
            if not file.exists():
                broken.append(f"{page.relative_to(root)}: {target}")
            elif anchor and file.suffix == ".md":
                headings = re.findall(r"^#+ (.*)$", file.read_text(), flags=re.M)
                if anchor not in {_slug(h) for h in headings}:
                    broken.append(f"{page.relative_to(root)}: {target} (no such heading)")
    assert not broken, "\n".join(broken)


def _example_block() -> str:
    """The code bench/wrapper_example.py runs as the wrapper example (between its markers)."""
    import textwrap
    from pathlib import Path

    source = (Path(__file__).resolve().parents[1] / "bench/wrapper_example.py").read_text()
    block = re.search(r"# example:start\n(.*?)\n\s*# example:end", source, re.S).group(1)
    return textwrap.dedent(block)


@pytest.mark.parametrize("page", ["README.md", "docs/wrappers.md"])
def test_wrapper_example_is_what_the_bench_runs(page):
    """The README's and docs/wrappers.md's SB3 wrapper example is the code the bench measures:
    the same lines, except the first (the bench passes seed, budget and warm-up in, the same
    values) and the bench's own evaluation callback beside MetricCallback."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / page).read_text()
    shown = re.search(r"```python\n(seed, total_steps, WARM_UP = .*?)```", text, re.S).group(1)
    first, _, rest = shown.partition("\n")
    source = (Path(__file__).resolve().parents[1] / "bench/wrapper_example.py").read_text()
    assert first == "seed, total_steps, WARM_UP = 0, 20_000, 10 * 200"
    assert "WARM_UP = 10 * 200" in source and 'default=20_000, help="the SAC example' in source
    ran = _example_block().replace(
        "callback=[MetricCallback(), callback]", "callback=MetricCallback()"
    )
    assert "[MetricCallback(), callback]" in _example_block()  # the substitution above applies
    assert rest.rstrip("\n") == ran.rstrip("\n")
    assert '"specs/pendulum_hybrid.yaml"' in rest and "bench/results/wrapper_example.md" in text
