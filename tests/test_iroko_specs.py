"""The shipped Iroko specs: the paper's column stays the paper's, the tuned ones load and say
which action mode every method of their comparison uses."""

import pytest

from metricwrap.loader import load_spec
from metricwrap.plan import Plan


@pytest.mark.parametrize(
    "path, action_mode, actor_lr",
    [
        ("specs/iroko_paper.yaml", None, 8e-5),  # the paper's LR4GPM table, Iroko column
        ("specs/iroko.yaml", None, 3e-4),  # make run
        ("specs/iroko_learned.yaml", None, 3e-4),  # make run until 2026-12-18
        ("specs/iroko_log.yaml", "log", 1e-3),
    ],
)
def test_iroko_specs(path, action_mode, actor_lr):
    spec = load_spec(path)
    assert spec.env.kwargs.get("action_mode") == action_mode
    assert spec.agent.params["learning_rate"] == actor_lr
    assert Plan.of(spec).metric is not None


def test_make_run_is_the_exact_gradient_of_an_open_loop_policy():
    # every ν component of make run's metric decomposes: nothing is learned or selected, and
    # the actor trains its state-independent part only (docs/RESULTS.md, fifth session)
    plan = Plan.of(load_spec("specs/iroko.yaml"))
    assert plan.exact is not None and plan.exact.learned == [] and plan.reward_dim == 3
    assert plan.spec.outer.candidates == 0
    assert plan.agent_config.state_lr_scale == 0.0
