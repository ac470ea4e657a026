"""The shipped Iroko specs: the paper's column stays the paper's, the tuned ones load and say
which action mode every method of their comparison uses."""

import pytest

from metricwrap.envs import make_vector_env
from metricwrap.loader import load_plan, load_spec, resolve


@pytest.mark.parametrize(
    "path, action_mode, actor_lr",
    [
        ("specs/iroko_paper.yaml", None, 8e-5),  # the paper's LR4GPM table, Iroko column
        ("specs/iroko.yaml", None, 3e-4),  # make run
        ("specs/iroko_learned.yaml", None, 3e-4),  # LR4GPM, both components learned
        ("specs/iroko_log.yaml", "log", 1e-3),
    ],
)
def test_iroko_specs(path, action_mode, actor_lr):
    spec = load_spec(path)
    assert spec.env.kwargs.get("action_mode") == action_mode
    assert spec.agent.params["learning_rate"] == actor_lr
    assert resolve(spec).metric is not None


def test_make_run_is_the_exact_gradient_of_one_policy_shared_by_every_host():
    # every ν component of make run's metric decomposes: nothing is learned or selected; one
    # actor network serves the 16 hosts, each on its own block of the hosts view (docs/RESULTS.md,
    # Iroko), with its learning rates decaying to 0 at the end of the run
    plan = load_plan("specs/iroko.yaml")
    exact = plan.reward.exact
    assert exact is not None and exact.learned == [] and plan.reward.dim == 3
    assert plan.spec.outer.candidates == 0
    config = plan.training.agent_config
    assert config.actor.shared and config.actor.state_lr_scale == 1.0
    assert plan.spec.env.kwargs["observation"] == "hosts"
    assert config.lr_anneal.steps == plan.spec.train.total_steps and config.lr_anneal.end == 0
    envs = make_vector_env(plan.spec.env)
    try:  # 16 hosts × (rate + 3 path features): blocks the shared actor reads one by one
        assert envs.single_observation_space.shape == (64,)
        assert envs.single_action_space.shape == (16,)
    finally:
        envs.close()
