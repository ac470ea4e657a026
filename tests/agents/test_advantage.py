"""GAE and the metric-aware advantages against numbers worked out by hand."""

from __future__ import annotations

import doctest

import pytest
import torch

from metricwrap.agents import advantage as advantage_module
from metricwrap.agents import normalizer as normalizer_module
from metricwrap.agents.advantage import chain_rule_advantage, gae, paper_advantage
from metricwrap.reward.chain_rule import critic_j_hat

GAMMA, LAM = 0.5, 0.5  # γλ = 0.25: every number below is exact in binary floating point


def t(rows) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.float32)


# T=3 steps, N=2 envs, D=2 components. Env 0 terminates at t=1; env 1 is truncated at t=1.
REWARDS = t([[[1, 0], [0, 1]], [[1, 2], [2, 0]], [[1, 0], [0, 4]]])
VALUES = t([[[1, 1], [0, 2]], [[2, 2], [1, 1]], [[4, 0], [2, 2]]])
NEXT_VALUE = t([[8, 4], [6, 2]])
# 99 where no truncation happens: these entries must be ignored.
BOOTSTRAP = t([[[99, 99], [99, 99]], [[99, 99], [10, 20]], [[99, 99], [99, 99]]])
TERMINATED = torch.tensor([[False, False], [True, False], [False, False]])
TRUNCATED = torch.tensor([[False, False], [False, True], [False, False]])

# By hand, δ_t = r_t + γ(1 − term_t)V_next − V_t and A_t = δ_t + γλ(1 − done_t)A_{t+1}:
# env 0  t2: δ = [1 + 4 − 4, 0 + 2 − 0] = [1, 2]            A = [1, 2]
#        t1: terminated, δ = [1 − 2, 2 − 2] = [−1, 0]       A = [−1, 0]   (cut)
#        t0: δ = [1 + 1 − 1, 0 + 1 − 1] = [1, 0]            A = [1 − 0.25, 0] = [0.75, 0]
# env 1  t2: δ = [0 + 3 − 2, 4 + 1 − 2] = [1, 3]            A = [1, 3]
#        t1: truncated, V_next = [10, 20]: δ = [2 + 5 − 1, 0 + 10 − 1] = [6, 9]   A = [6, 9] (cut)
#        t0: δ = [0 + 0.5 − 0, 1 + 0.5 − 2] = [0.5, −0.5]   A = [0.5 + 1.5, −0.5 + 2.25] = [2, 1.75]
# Returns = A + V.
ADVANTAGES = t([[[0.75, 0], [2, 1.75]], [[-1, 0], [6, 9]], [[1, 2], [1, 3]]])
RETURNS = t([[[1.75, 1], [2, 3.75]], [[1, 2], [7, 10]], [[5, 2], [3, 5]]])


def run_gae(rewards=REWARDS, terminated=TERMINATED, truncated=TRUNCATED, gamma=GAMMA, lam=LAM):
    return gae(rewards, VALUES, BOOTSTRAP, NEXT_VALUE, terminated, truncated, gamma, lam)


def test_gae_hand_computed():
    advantages, returns = run_gae()
    assert torch.equal(advantages, ADVANTAGES)
    assert torch.equal(returns, RETURNS)


def test_termination_cuts_the_bootstrap():
    advantages, _ = run_gae()
    assert advantages[1, 0].tolist() == [-1.0, 0.0]  # r − V, no γV_next
    # Without the termination env 0 would bootstrap from V(s_2) = [4, 0] and chain A_2.
    advantages, _ = run_gae(terminated=torch.zeros(3, 2, dtype=torch.bool))
    # δ_1 = [1 + 2 − 2, 2 + 0 − 2] = [1, 0]; A_1 = δ_1 + 0.25·[1, 2] = [1.25, 0.5]
    assert advantages[1, 0].tolist() == [1.25, 0.5]


def test_truncation_bootstraps_from_final_observation_value():
    advantages, _ = run_gae()
    assert advantages[1, 1].tolist() == [6.0, 9.0]
    # The same step treated as a termination loses γ·V(final_obs) = [5, 10].
    advantages, _ = run_gae(terminated=TRUNCATED, truncated=torch.zeros(3, 2, dtype=torch.bool))
    assert advantages[1, 1].tolist() == [1.0, -1.0]


def test_components_are_independent():
    changed = REWARDS.clone()
    changed[..., 1] = 7.0
    advantages, _ = run_gae(rewards=changed)
    assert torch.equal(advantages[..., 0], ADVANTAGES[..., 0])
    assert not torch.equal(advantages[..., 1], ADVANTAGES[..., 1])


def test_lambda_one_gives_bootstrapped_reward_to_go():
    rewards = t([[[1]], [[2]], [[3]]])
    zeros = torch.zeros(3, 1, 1)
    no = torch.zeros(3, 1, dtype=torch.bool)
    _, returns = gae(rewards, zeros, zeros, t([[4]]), no, no, gamma=1.0, lam=1.0)
    assert returns.flatten().tolist() == [10.0, 9.0, 7.0]  # 1+2+3+4, 2+3+4, 3+4


def test_gae_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match=r"next_value must have shape \(2, 2\); got \(2, 1\)"):
        gae(REWARDS, VALUES, BOOTSTRAP, NEXT_VALUE[:, :1], TERMINATED, TRUNCATED, GAMMA, LAM)


def test_paper_advantage_product_metric():
    # ρ̂(x) = x0·x1; Â = ρ̂(G) − ρ̂(V):
    # env 0: 1.75·1 − 1·1 = 0.75,  1·2 − 2·2 = −2,  5·2 − 4·0 = 10
    # env 1: 2·3.75 − 0·2 = 7.5,   7·10 − 1·1 = 69, 3·5 − 2·2 = 11
    adv = paper_advantage(RETURNS, VALUES, lambda x: x[..., 0] * x[..., 1])
    assert torch.equal(adv, t([[0.75, 7.5], [-2, 69], [10, 11]]))


def test_paper_advantage_log_sum_metric():
    adv = paper_advantage(t([[[1.0, 2.0]]]), t([[[0.5, 0.5]]]), lambda x: torch.log(x.sum(-1)))
    assert torch.allclose(adv, torch.log(t([[3.0]])))  # log 3 − log 1


def test_chain_rule_weights_are_metric_gradient():
    # ρ̂(x) = log x0 + 2·x1 at Ĵ = [4, 1]: ∇ρ̂ = (1/4, 2); Â = A0/4 + 2·A1
    # env 0: 0.1875, −0.25, 0.25 + 4;   env 1: 0.5 + 3.5, 1.5 + 18, 0.25 + 6
    def rho(x):
        return torch.log(x[..., 0]) + 2 * x[..., 1]

    adv = chain_rule_advantage(ADVANTAGES, t([4, 1]), rho)
    assert torch.equal(adv, t([[0.1875, 4.0], [-0.25, 19.5], [4.25, 6.25]]))
    assert not adv.requires_grad


def test_chain_rule_rejects_non_finite_gradient():
    with pytest.raises(ValueError, match="not finite"):
        chain_rule_advantage(ADVANTAGES, t([0, 1]), lambda x: torch.log(x[..., 0]) + x[..., 1])


def test_rho_hat_must_reduce_the_last_axis():
    with pytest.raises(ValueError, match="rho_hat must map shape"):
        paper_advantage(RETURNS, VALUES, lambda x: x)


def test_identity_metric_reduces_both_estimators_to_gae():
    rewards, values = REWARDS[..., :1], VALUES[..., :1]
    advantages, returns = gae(
        rewards, values, BOOTSTRAP[..., :1], NEXT_VALUE[:, :1], TERMINATED, TRUNCATED, GAMMA, LAM
    )

    def identity(x):
        return x[..., 0]

    assert torch.equal(paper_advantage(returns, values, identity), advantages[..., 0])
    j_hat = critic_j_hat(values, torch.ones(3, 2, dtype=torch.bool))
    assert torch.equal(chain_rule_advantage(advantages, j_hat, identity), advantages[..., 0])


def test_j_hat_is_mean_value_at_episode_starts():
    starts = torch.tensor([[True, False], [False, False], [True, True]])
    # V at (0,0) = [1, 1], (2,0) = [4, 0], (2,1) = [2, 2] → [7/3, 1]
    assert torch.allclose(critic_j_hat(VALUES, starts), t([7 / 3, 1]))


def test_j_hat_falls_back_to_all_states():
    none = torch.zeros(3, 2, dtype=torch.bool)
    # comp 0: (1+0+2+1+4+2)/6, comp 1: (1+2+2+1+0+2)/6
    assert torch.allclose(critic_j_hat(VALUES, none), t([10 / 6, 8 / 6]))


@pytest.mark.parametrize("module", [advantage_module, normalizer_module])
def test_docstring_examples(module):
    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0
