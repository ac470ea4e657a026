"""Per-agent credit for a shared actor (``agent.params.per_agent``): the per-agent form of a ν
component (``agents(total, parts)``), each agent's GAE and chain-rule advantage, the factorised
surrogate, the refusals, an end-to-end run, and `make run`'s numbers unchanged with it off."""

import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium.spaces import Box, Discrete

from metricwrap.agents.ppo import PPOAgent, PPOConfig, Rollout
from metricwrap.agents.ppo.per_agent import agent_advantages, agent_rewards
from metricwrap.agents.ppo.update import clipped_surrogate
from metricwrap.errors import ExprError, RunError
from metricwrap.expr import NuExpr
from metricwrap.expr.agents import agent_form
from metricwrap.expr.agents import agent_rewards as component_agent_rewards
from metricwrap.expr.decompose import decompose
from metricwrap.metrics import Metric
from metricwrap.reward.exact import ExactTerms, decompositions
from metricwrap.reward.source import ExactReward
from metricwrap.spec import MetricSpec
from metricwrap.train import checkpoint

ROOT = Path(__file__).resolve().parents[1]


def two_host_rollout(values: torch.Tensor, info: dict | None = None) -> Rollout:
    """T = 2 steps of N = 1 env, one episode of 2 steps (ends at t = 1); A·D value columns."""
    T, N = 2, 1
    z = torch.zeros(T, N)
    cols = values.shape[-1]
    return Rollout(
        obs=torch.zeros(T, N, 2),
        actions=torch.zeros(T, N, 2),
        env_actions=torch.zeros(T, N, 2),
        logprobs=torch.zeros(T, N, 2),
        values=values,
        terminated=torch.tensor([[False], [True]]),
        truncated=z.bool(),
        bootstrap_values=torch.zeros(T, N, cols),
        next_value=torch.zeros(N, cols),
        env_reward=z,
        episode_start=torch.tensor([[True], [False]]),
        info=info or {},
    )


# host 0 receives r = [1, 2], host 1 r = [3, 0] (A = 2 agents, D = 1 component)
REWARDS = torch.tensor([[[[1.0], [3.0]]], [[[2.0], [0.0]]]])  # (T, N, A, D)


def test_per_host_gae_and_advantages_by_hand():
    """γ = 0.5, λ = 0.5. Host 0: V = [1, 0.5]: δ_1 = 2 − 0.5 = 1.5, A_1 = 1.5;
    δ_0 = 1 + 0.5·0.5 − 1 = 0.25, A_0 = 0.25 + 0.25·1.5 = 0.625. Host 1: V = [0, 1]:
    δ_1 = 0 − 1 = −1; δ_0 = 3 + 0.5·1 = 3.5, A_0 = 3.5 − 0.25 = 3.25. The global
    Ĵ = Σ_i V_i(s_0) = 1 + 0 = 1; ρ(J) = J² gives w = 2Ĵ = 2, so Â = 2·A^GAE per host."""
    values = torch.tensor([[[1.0, 0.0]], [[0.5, 1.0]]])  # (T, N, A·D): host 0, host 1
    cfg = PPOConfig(gamma=0.5, gae_lambda=0.5, per_agent=True, bootstrap_timeouts=False)
    adv, returns, rho_of_j = agent_advantages(
        two_host_rollout(values), REWARDS, lambda j: j.square().sum(-1), cfg
    )
    assert adv.shape == (2, 1, 2)
    assert adv[:, 0].tolist() == [[1.25, 6.5], [3.0, -2.0]]  # 2 · [[0.625, 3.25], [1.5, −1]]
    assert returns[:, 0].tolist() == [[1.625, 3.25], [2.0, 0.0]]  # A + V
    assert rho_of_j == 1.0  # ρ(Ĵ) = 1²


def test_chain_rule_weight_is_taken_at_the_sum_over_hosts():
    """λ = 1, V = 0: host 0's return from s_0 is 1 + 0.5·2 = 2, host 1's 3; Ĵ (the λ-returns
    at the start, the critic's being 0 outside log's domain) = 2 + 3 = 5, w = ∇ log = 1/5."""
    cfg = PPOConfig(gamma=0.5, gae_lambda=1.0, per_agent=True, bootstrap_timeouts=False)
    adv, returns, rho_of_j = agent_advantages(
        two_host_rollout(torch.zeros(2, 1, 2)), REWARDS, lambda j: torch.log(j).sum(-1), cfg
    )
    assert returns[:, 0].tolist() == [[2.0, 3.0], [2.0, 0.0]]
    assert adv[:, 0].flatten().tolist() == pytest.approx([0.4, 0.6, 0.4, 0.0], rel=1e-6)
    assert rho_of_j == pytest.approx(math.log(5.0))


def test_factorised_surrogate_by_hand():
    """ε = 0.25. Sample 0: min(1.5·1, 1.25·1) = 1.25 and min(0.5·−1, 0.75·−1) = −0.75;
    sample 1: min(1·2, 1·2) = 2 and min(0.5·1, 0.75·1) = 0.5. Σ_i then mean over samples:
    ((1.25 − 0.75) + (2 + 0.5)) / 2 = 1.5, the loss −1.5. The joint ratio with the sum of the
    advantages would clip differently: ω = 0.75 and 0.5 with Â = 0 and 3 give −0.75."""
    ratio = torch.tensor([[1.5, 0.5], [1.0, 0.5]])
    adv = torch.tensor([[1.0, -1.0], [2.0, 1.0]])
    assert clipped_surrogate(ratio, adv, 0.25).item() == -1.5
    joint = ratio.prod(-1)
    assert clipped_surrogate(joint, adv.sum(-1), 0.25).item() == -0.75


def test_factorised_log_prob_is_the_actors_summed():
    agent = PPOAgent(
        Box(-1, 1, (4,)), Box(0.0, 1.0, (2,)), 1,
        PPOConfig(hidden_sizes=[8], per_agent=True, rescale_actions=False), seed=0,
    )  # fmt: skip
    obs, actions = torch.randn(5, 4), torch.rand(5, 2)
    per_dim, _ = agent._log_prob(obs, actions)
    joint, _ = agent.actor.log_prob_entropy(obs, actions)
    assert per_dim.shape == (5, 2)
    assert torch.allclose(per_dim.sum(-1), joint, atol=1e-6)
    assert agent.critic[-1].out_features == 2  # A · D values


# ---- the per-agent form of a ν component -----------------------------------------------


def test_agents_reads_its_total_and_gives_each_agent_its_part():
    nu = NuExpr("1e-6 * sum(agents(info.b, info.b_host))")
    # ν reads the total only: the recorded episode need not hold the parts
    assert nu.evaluate({"info.b": np.array([1e6, 3e6])}) == 4.0
    d = decompose(nu)
    fields = {"info.b": np.array([3e6, 1e6]), "info.b_host": np.array([[1e6, 2e6], [0.0, 1e6]])}
    assert d.evaluate(fields).tolist() == [3.0, 1.0]
    assert component_agent_rewards(d, fields).tolist() == [[1.0, 2.0], [0.0, 1.0]]


def test_mean_over_a_common_factor_splits_per_agent():
    d = decompose(NuExpr("8 * mean(agents(info.b, info.p) / info.s) - sum(agents(info.c, info.q))"))
    fields = {
        "info.b": np.array([4.0]), "info.p": np.array([[1.0, 3.0]]), "info.s": np.array([0.5]),
        "info.c": np.array([1.0]), "info.q": np.array([[0.25, 0.75]]),
    }  # fmt: skip
    # 8 · p_i / s / L − q_i, L = 4: [8·2/4 − 0.25, 8·6/4 − 0.75]
    assert component_agent_rewards(d, fields, length=4).tolist() == [[3.75, 11.25]]


@pytest.mark.parametrize(
    ("source", "reason"),
    [
        ("sum(info.a)", "info.a is not split over agents (wrap it in agents(total, parts))"),
        (
            "sum(agents(info.a, info.p) + info.c)",
            "info.c is not split over agents (wrap it in agents(total, parts))",
        ),
        (
            "sum(agents(info.a, info.p) * agents(info.b, info.q))",
            "a product (agents(info.a, info.p) * agents(info.b, info.q)) is not a sum over agents",
        ),
        (
            "sum(log(agents(info.a, info.p)))",
            "log(agents(info.a, info.p)) is not a sum over agents",
        ),
        ("length()", "length() counts steps, not a sum over agents"),
        ("max(info.a)", "max() over time has no per-step reward"),
    ],
)
def test_components_without_a_per_agent_form_say_why(source, reason):
    assert agent_form(decompose(NuExpr(source))) == reason


def test_agents_takes_a_total_and_its_parts():
    with pytest.raises(ExprError, match=r"agents\(total, parts\) takes two per-step values"):
        NuExpr("sum(agents(info.a))")


# ---- refusals ------------------------------------------------------------------------------


def exact_source(components: dict[str, str]) -> ExactReward:
    m = Metric(MetricSpec(components=components, aggregator=" + ".join(components)))
    return ExactReward(ExactTerms(m, decompositions(m, None), None, gamma=1.0))


def rollout_with(info: dict) -> Rollout:
    return two_host_rollout(torch.zeros(2, 1, 2), info)


def test_refused_where_a_component_is_not_a_sum_over_agents():
    reward = exact_source({"u": "sum(agents(info.a, info.p))", "y": "sum(info.a)"})
    info = {
        "a": torch.ones(2, 1, dtype=torch.float64),
        "p": torch.full((2, 1, 2), 0.5, dtype=torch.float64),
    }
    with pytest.raises(RunError, match=r"^metric\.components\.y: agent\.params\.per_agent needs"):
        agent_rewards(reward, rollout_with(info), 2)


def test_refused_where_the_reward_is_learned():
    with pytest.raises(
        RunError, match=r"^agent\.params\.per_agent: .*this run's reward is EnvReward"
    ):
        from metricwrap.reward.source import EnvReward

        agent_rewards(EnvReward(), rollout_with({}), 2)


def test_refused_where_parts_do_not_sum_to_the_total_or_the_action_has_other_dimensions():
    reward = exact_source({"u": "sum(agents(info.a, info.p))"})
    parts = torch.tensor([[[0.5, 0.5]], [[0.5, 0.25]]], dtype=torch.float64)
    info = {"a": torch.ones(2, 1, dtype=torch.float64), "p": parts}
    with pytest.raises(
        RunError,
        match=r"^metric\.components\.u: .*the parts sum to 0\.75 at a step whose total is 1",
    ):
        agent_rewards(reward, rollout_with(info), 2)
    info["p"] = torch.full((2, 1, 2), 0.5, dtype=torch.float64)
    assert agent_rewards(reward, rollout_with(info), 2)[..., 0].tolist() == [[[0.5, 0.5]]] * 2
    with pytest.raises(RunError, match="have 2 entries per step but the action has 3 dimensions"):
        agent_rewards(reward, rollout_with(info), 3)


def test_refused_for_a_discrete_action_and_the_paper_advantage():
    with pytest.raises(ValueError, match="per_agent makes each dimension of a Box action an agent"):
        PPOAgent(Box(-1, 1, (3,)), Discrete(3), 1, PPOConfig(per_agent=True), seed=0)
    with pytest.raises(ValueError, match="advantage: paper has no per-agent form"):
        PPOConfig(per_agent=True, advantage="paper")


def cli(*args: str, timeout: int = 900) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", "from metricwrap.cli import main; main()", *args],
        capture_output=True, text=True, cwd=ROOT, timeout=timeout,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )  # fmt: skip


def test_cli_locates_the_refusal_of_the_paper_advantage():
    out = cli("check", "specs/iroko_per_host.yaml", "--set", "agent.params.advantage=paper")
    assert out.returncode == 2
    assert "specs/iroko_per_host.yaml" in out.stderr and "agent.params" in out.stderr
    assert "advantage: paper has no per-agent form" in out.stderr


def test_cli_refuses_per_agent_on_the_dumbbell_spec_whose_metric_is_learned(tmp_path):
    """specs/iroko_dumbbell.yaml's catalog metric (log throughput − log delay per episode) has
    components that are not sums over hosts: the run stops at its first update, naming one."""
    out = cli(
        "train", "specs/iroko_dumbbell.yaml", "--steps", "1024", "--no-progress",
        "--set", "agent.params.per_agent=true", "--set", "agent.params.num_steps=128",
        "--set", "outer.initial_trajectories=4", "--set", "outer.candidates=0",
        "--out", str(tmp_path / "run"),
    )  # fmt: skip
    assert out.returncode == 2, out.stderr[-2000:]
    assert "agent.params.per_agent" in out.stderr
    assert "this run's reward is LearnedReward" in out.stderr


# ---- end to end ---------------------------------------------------------------------------


DUMBBELL = ["--set", "env.kwargs.topology=dumbbell", "--set", "env.kwargs.traffic=incast"]
SHORT = ["--steps", "2048", "--set", "train.eval_every=1024", "--set", "train.eval_sets=1"]


def rows(run: Path) -> list[dict]:
    with open(run / "metrics.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_train_per_host_on_the_dumbbell(tmp_path):
    """specs/iroko_per_host.yaml on the dumbbell (4 hosts): a centralised critic of 4 × 3
    values, per-agent updates, and the metric evaluated on the true ρ."""
    out = cli("train", "specs/iroko_per_host.yaml", *DUMBBELL, *SHORT, "--no-progress",
              "--out", str(tmp_path / "run"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    table = rows(tmp_path / "run")
    evals = [float(r["metric"]) for r in table if r["metric"]]
    assert len(evals) == 3 and all(math.isfinite(v) for v in evals)
    assert evals[-1] > evals[0]  # 0.1 of capacity to start; the dumbbell's incast rewards more
    updates = [r for r in table if r["policy_loss"]]
    assert len(updates) == 2 and all(math.isfinite(float(r["value_loss"])) for r in updates)
    critic = checkpoint.load(tmp_path / "run" / "checkpoint.pt")["agent"]["critic"]
    assert critic["4.weight"].shape == (12, 128)  # (A·D, hidden): 4 hosts × 3 components


# ``make run``'s spec on the dumbbell, 2,048 steps, seed 0, per_agent off: the numbers the
# commit before per_agent (88475b0) gave on this kind of machine. The per-agent code paths
# must leave them unchanged, to the bit.
PINNED = {
    "metric": [-0.5665867431844763, -0.5099083778823956, -0.4213486058862952],
    "nu/delay_bytes": [0.9974865590957049, 1.0556553515789344, 1.1534085700237482],
    "policy_loss": [-0.007804951164871454, -0.017325716093182564],
    "value_loss": [0.014436615630984306, 0.01820782758295536],
    "approx_kl": [0.00805810745805502, 0.013414721004664898],
}


@pytest.mark.slow
def test_shared_spec_unchanged_with_per_agent_off(tmp_path):
    """specs/iroko_shared.yaml (make run's spec before per-host credit: one scalar advantage)
    trains as it did before per_agent existed, to the bit."""
    out = cli("train", "specs/iroko_shared.yaml", *DUMBBELL, *SHORT, "--no-progress",
              "--out", str(tmp_path / "run"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    table = rows(tmp_path / "run")
    for key, expected in PINNED.items():
        assert [float(r[key]) for r in table if r[key]] == expected, key


def test_per_host_spec_is_the_shared_spec_with_per_agent_credit():
    """specs/iroko_per_host.yaml differs from specs/iroko_shared.yaml only where per-agent
    credit needs it, and its exact rewards are the shared spec's to the bit; the hosts' parts
    sum to them."""
    from metricwrap.envs.iroko import IrokoEnv
    from metricwrap.loader import load_plan

    base, per_host = load_plan("specs/iroko_shared.yaml"), load_plan("specs/iroko_per_host.yaml")
    a, b = base.spec.model_dump(), per_host.spec.model_dump()
    assert b["env"]["kwargs"] == {**a["env"]["kwargs"], "per_host_info": True}
    assert b["agent"]["params"] == {**a["agent"]["params"], "per_agent": True}
    assert b["train"] == a["train"] and b["outer"] == a["outer"]
    assert per_host.reward.exact.agent_refusal() is None

    env = IrokoEnv(**per_host.spec.env.kwargs)
    env.reset(seed=3)
    steps = [env.step(np.full(16, rate))[4] for rate in (0.3, 1.0, 0.05, 0.6)]
    fields = {f"info.{k}": np.array([s[k] for s in steps]) for k in steps[0]}
    exact = base.reward.exact.rewards(fields)
    assert np.array_equal(per_host.reward.exact.rewards(fields), exact)
    parts = per_host.reward.exact.agent_rewards(fields)  # (4 steps, 16 hosts, 3 components)
    assert parts.shape == (4, 16, 3)
    assert np.allclose(parts.sum(1), exact, rtol=1e-5)
    assert exact[1].tolist() != exact[0].tolist() and (parts[1] > 0).any()


def test_make_run_is_the_per_host_spec_with_sigma_annealed_further():
    """make run (specs/iroko.yaml) is specs/iroko_per_host.yaml with σ annealed to 0.005 over
    the whole run instead of 0.03 over 150k steps (docs/RESULTS.md, Iroko)."""
    from metricwrap.loader import load_plan

    run, per_host = load_plan("specs/iroko.yaml"), load_plan("specs/iroko_per_host.yaml")
    a, b = run.spec.model_dump(), per_host.spec.model_dump()
    schedule = a["agent"]["params"].pop("log_std_anneal")
    assert schedule == {"end": -5.3, "steps": a["train"]["total_steps"]}
    assert b["agent"]["params"].pop("log_std_anneal") == {"end": -3.5, "steps": 150_000}
    for key in ("env", "metric", "reward", "outer", "agent", "train"):
        assert a[key] == b[key], key
    assert run.training.agent_config.per_agent
