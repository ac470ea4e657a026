"""The expression language: whitelist, columns of errors, numbers from hand computation."""

import numpy as np
import pytest
import torch

from metricwrap.errors import ExprError
from metricwrap.expr import MissingFieldError, NuExpr, RhoExpr, StepExpr


@pytest.mark.parametrize(
    "source, col, fragment",
    [
        ("__import__('os').system('ls')", 1, "dunder"),
        ("a + lg(b)", 5, "unknown function 'lg'; did you mean 'log'"),
        ("a.real", 1, "attribute access is not allowed"),
        ("(lambda: 1)()", 1, "only calls of named functions"),
        ("sum([i for i in x])", 5, "ListComp is not allowed"),
        ("x[a]", 3, "constant integer subscripts"),
        ("a if b else 1", 1, "IfExp is not allowed"),
        ("a +", 4, "syntax error"),
        ("open('f')", 1, "unknown function 'open'"),
        ("a and b", 1, "BoolOp is not allowed"),
        ("c", 1, "unknown name 'c'"),
        ("x[5]", 3, "index 5 out of range"),
        ("ggf(x, [1, 2])", 8, "ggf weights have length 2, x has 3"),
        ("'a'", 1, "only numbers"),
    ],
)
def test_rejected_expressions_name_the_column(source, col, fragment):
    with pytest.raises(ExprError) as err:
        RhoExpr(source, ["a", "b", "cc"])
    assert err.value.col == col
    assert fragment in err.value.message


def test_rho_numbers_by_hand():
    rho = RhoExpr("log(a) - 0.5 * log(b) + (a > b) + x[1] ** 2", ["a", "b"])
    x = np.array([[4.0, 2.0], [1.0, 3.0]])
    expected = [np.log(4) - 0.5 * np.log(2) + 1 + 4, 0 - 0.5 * np.log(3) + 0 + 9]
    np.testing.assert_allclose(rho.numpy(x), expected)
    np.testing.assert_allclose(rho.torch(torch.tensor(x)).numpy(), expected)


def test_ggf_sorts_values_and_keeps_weight_order():
    # values sorted ascending (1, 2, 5); weights applied in the order given
    assert RhoExpr("ggf(x, [0.6, 0.3, 0.1])", ["a", "b", "c"]).numpy(
        np.array([5.0, 1.0, 2.0])
    ) == pytest.approx(0.6 * 1 + 0.3 * 2 + 0.1 * 5)
    assert RhoExpr("ggf(x, [0.1, 0.3, 0.6])", ["a", "b", "c"]).numpy(
        np.array([5.0, 1.0, 2.0])
    ) == pytest.approx(0.1 * 1 + 0.3 * 2 + 0.6 * 5)


def test_aggregates_of_scalars_and_vectors():
    x = np.array([1.0, 2.0, 3.0])
    names = ["a", "b", "c"]
    assert RhoExpr("min(a, b) + max(x)", names).numpy(x) == pytest.approx(1 + 3)
    assert RhoExpr("mean(x) + sum(log(x))", names).numpy(x) == pytest.approx(2 + np.log(6))
    assert RhoExpr("log_sum_exp(x)", names).numpy(x) == pytest.approx(np.log(np.exp(x).sum()))
    assert RhoExpr("geo_mean(a, c)", names).numpy(x) == pytest.approx(np.sqrt(3))
    assert RhoExpr("power(b, 3)", names).numpy(x) == pytest.approx(8)


def test_torch_is_differentiable():
    rho = RhoExpr("log(a) + 2 * b", ["a", "b"])
    x = torch.tensor([2.0, 5.0], requires_grad=True)
    rho.torch(x).backward()
    assert x.grad.tolist() == pytest.approx([0.5, 2.0])


def test_nu_reducers_by_hand():
    traj = {
        "reward": np.array([1.0, 2.0, 3.0, 4.0]),
        "obs": np.array([[0.0, 1.0], [0.0, 2.0], [0.0, 3.0], [0.0, 5.0]]),
        "info.crashed": np.array([0.0, 0.0, 1.0, 0.0]),
        "info.offset": np.array([-1.0, 1.0, -2.0, 2.0]),
    }
    cases = {
        "discounted_sum(reward, 0.5)": 1 + 1 + 0.75 + 0.5,
        "sum(reward) + length()": 10 + 4,
        "mean(abs(info.offset))": 1.5,
        "last(obs[1]) - first(obs[1])": 4.0,
        "max(reward) - min(reward)": 3.0,
        "any(info.crashed) + all(info.crashed)": 1.0,
        "std(reward)": np.std([1, 2, 3, 4]),
        "exp(-0.5 * discounted_sum(reward, 1))": np.exp(-5.0),
        "sum(obs[1] * (reward > 2))": 8.0,
    }
    for source, expected in cases.items():
        assert NuExpr(source).evaluate(traj) == pytest.approx(expected), source
        assert NuExpr(source).evaluate(traj, backend="torch") == pytest.approx(expected), source


def test_nu_errors():
    with pytest.raises(ExprError, match="must reduce per-step fields"):
        NuExpr("reward + 1")
    with pytest.raises(ExprError, match="'gamma' must be a constant"):
        NuExpr("discounted_sum(reward, reward)")
    with pytest.raises(MissingFieldError, match="info.speed"):
        NuExpr("mean(info.speed)").evaluate({"reward": np.zeros(2)})


def test_step_expression_elementwise():
    r = StepExpr("info.progress - 0.1 * abs(info.offset) - 5 * info.crashed")
    out = r.evaluate(
        {
            "info.progress": np.array([1.0, 2.0]),
            "info.offset": np.array([-1.0, 0.0]),
            "info.crashed": np.array([0.0, 1.0]),
        }
    )
    np.testing.assert_allclose(out, [0.9, -3.0])
    with pytest.raises(ExprError):
        StepExpr("sum(reward)")
