"""``metricwrap check``: is the metric wired to real fields before hours of training?

Runs a few episodes of a uniformly random policy in the real env and evaluates every ν
component and ρ on them (:func:`run_check`), and words what the plan decided about the reward
(:func:`describe_reward`: which components have an exact per-step reward, and why not).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from .data.collection import RandomPolicy, collect_episodes
from .data.runner import EnvRunner, StepCounter
from .data.trajectory import Trajectory
from .envs import make_vector_env
from .envs.make import time_limit
from .errors import SpecError
from .expr.decompose import Decomposition
from .methods import LR4GPM
from .metrics import Certificate, Metric
from .metrics.metric import ComponentError
from .plan import Plan
from .reward.exact import decompositions, fixed_length
from .reward.shaping import flat_rho
from .reward.source import EngineeredReward
from .spec import Spec

#: ν's scale beyond which check warns; the longest random episode train's preflight plays; the
#: largest rollout (its observations) a run may allocate
SCALE_MOST, PREFLIGHT_STEPS, MOST_ROLLOUT_BYTES = 1e6, 2_000, 4 * 2**30


@dataclass
class CheckReport:
    metric: Metric
    certificate: Certificate
    trajectories: list[Trajectory]
    nus: np.ndarray  # (episodes, D)
    rho: float  # ρ(mean ν) over the episodes

    @property
    def env_steps(self) -> int:
        return sum(t.length for t in self.trajectories)


def resolved_config(spec: Spec) -> dict:
    """The spec as ``check`` prints it: every field with its default, and a catalog metric's
    components, aggregator and parameters as the catalog defines them (what is compiled).

    Example:
        >>> from metricwrap.loader import load_spec_text
        >>> spec = load_spec_text('env: {id: CartPole-v1}\\nmetric: {catalog: standard_rl}')
        >>> resolved_config(spec)["metric"]["components"]
        {'ret': 'discounted_sum(reward, gamma)'}
    """
    import json

    from .metrics.metric import resolve_definition

    data = json.loads(spec.model_dump_json())
    if spec.metric.catalog is not None:
        components, aggregator, params = resolve_definition(spec.metric)
        data["metric"].update(components=components, aggregator=aggregator, params=params)
    return data


def random_episodes(
    spec: Spec,
    metric: Metric,
    episodes: int,
    seed: int,
    max_steps: int = 100_000,
    also: frozenset[str] = frozenset(),
) -> list[Trajectory]:
    """``episodes`` whole episodes of a uniformly random policy in one env, with the info
    fields ν reads and those in ``also``."""
    keys = None if metric.info_keys is None else metric.info_keys | also  # None: every key
    runner = EnvRunner(make_vector_env(spec.env, num_envs=1), StepCounter(), keys)
    try:
        return collect_episodes(RandomPolicy(runner), runner, episodes, "random", seed, max_steps)
    finally:
        runner.envs.close()


def run_check(
    plan: Plan, episodes: int = 3, seed: int | None = None, max_steps: int = 100_000
) -> CheckReport:
    """``episodes`` random episodes, every ν component and ρ evaluated on them; a located
    SpecError where a component cannot be evaluated or ρ is not finite, a UserError where no
    episode ends within ``max_steps`` steps."""
    spec, metric = plan.spec, plan.metric
    seed = spec.train.seed if seed is None else seed
    trajs = random_episodes(spec, metric, episodes, seed, max_steps, _step_keys(plan))
    if not trajs:
        raise _endless(plan, max_steps)
    nus, rho = validate(plan, trajs)
    return CheckReport(metric, metric.certificate(), trajs, nus, rho)


def _step_keys(plan: Plan) -> frozenset[str]:
    """The info fields the engineered reward reads per step (``train.engineered_reward``)."""
    engineered = plan.training.engineered
    return EngineeredReward(engineered).info_keys if engineered else frozenset()


def validate(plan: Plan, trajectories: list[Trajectory]) -> tuple[np.ndarray, float]:
    """ν of each trajectory and ρ of their mean, or a SpecError located in the spec: a
    component that cannot be evaluated (an index beyond the env's spaces, a missing info
    field, NaN), a ρ that is not finite there, an engineered reward reading an info field the
    env's steps do not carry, a rollout too large for memory."""
    spec, metric, src = plan.spec, plan.metric, plan.source
    _check_rollout_size(plan, trajectories[0].obs.shape[-1])
    wanted = _step_keys(plan)
    missing = sorted(wanted - _info_keys_seen(spec, PREFLIGHT_STEPS)) if wanted else []
    if missing:
        raise src.error(
            ["train", "engineered_reward"],
            f"reads info.{missing[0]}, which {spec.env.id}'s steps do not carry (on a "
            "random episode): name a field its step's info holds",
        )
    try:
        nus = np.stack([metric.nu(t.fields) for t in trajectories])
    except ComponentError as err:
        prefix = f"metric.components.{err.component}: "
        raise src.error(
            ["metric", "components", err.component], str(err).removeprefix(prefix)
        ) from None
    rho = metric.score(nus)
    if not math.isfinite(rho):
        means = ", ".join(f"{n} = {v:.6g}" for n, v in zip(metric.names, nus.mean(0)))
        message = (
            f"ρ = {rho} on the random policy's mean ν ({means}); a metric must be finite "
            f"where a policy can go (guard a log, a division or a root)"
        )
        where = ["metric", "aggregator" if spec.metric.aggregator else "catalog"]
        raise src.error(where, message)
    return nus, rho


def preflight(plan: Plan, max_steps: int = PREFLIGHT_STEPS) -> int:
    """What ``train`` validates before it creates a run directory: one random episode (in an
    env of its own, not counted in ``train.total_steps``) through :func:`validate`, with
    check's located messages. An env whose random episode does not end within ``max_steps``
    is left to the run where its time limit ends episodes within ``train.total_steps``, and
    refused (naming ``env.max_episode_steps``) where it does not. Returns the env steps it
    played."""
    spec = plan.spec
    trajs = random_episodes(spec, plan.metric, 1, spec.train.seed, max_steps, _step_keys(plan))
    if trajs:
        validate(plan, trajs)
        return trajs[0].length
    limit = time_limit(spec.env)
    if limit is None or limit > spec.train.total_steps:  # episodes that may outlast the run
        raise _endless(plan, max_steps)
    return max_steps


def _info_keys_seen(spec: Spec, max_steps: int) -> set[str]:
    """The info keys one env's steps carry over a random episode (its final step's included),
    scalar or not: what a per-step reward may read."""
    envs = make_vector_env(spec.env, num_envs=1)
    try:
        envs.reset(seed=spec.train.seed)
        envs.action_space.seed(spec.train.seed)
        seen: set[str] = set()
        for _ in range(max_steps):
            *_, terminated, truncated, info = envs.step(envs.action_space.sample())
            seen |= {k for k in info if not k.startswith("_")} | set(info.get("final_info", {}))
            if (terminated | truncated).any():
                break
        return seen
    finally:
        envs.close()


def _check_rollout_size(plan: Plan, obs_dim: int) -> None:
    """One rollout's observations must fit in memory: T·N·obs_dim float32 values, where the
    backend says T (its buffers are allocated whole)."""
    training, envs = plan.training, plan.spec.env.num_envs
    if training.backend.rollout_steps is None:
        return
    steps = int(training.backend.rollout_steps(training.agent_config))
    size = steps * envs * obs_dim * 4
    if size > MOST_ROLLOUT_BYTES:
        raise plan.source.error(
            ["agent", "params"],
            f"one rollout of {steps:,} steps × {envs} envs × {obs_dim} observation values needs "
            f"{size / 2**30:.1f} GiB for its observations alone (at most "
            f"{MOST_ROLLOUT_BYTES / 2**30:.0f} GiB): fewer rollout steps or env.num_envs",
        )


def _endless(plan: Plan, max_steps: int) -> SpecError:
    """No random episode ended within ``max_steps`` steps: located at the time limit."""
    limit = time_limit(plan.spec.env)
    lasts = "without end" if limit is None else f"up to {limit:,} steps"
    return plan.source.error(
        ["env", "max_episode_steps"] if plan.spec.env.max_episode_steps else ["env", "id"],
        f"no episode of a uniformly random policy ended within {max_steps:,} steps, and "
        f"episodes run {lasts}: ν scores whole episodes — set env.max_episode_steps",
    )


def describe_reward(
    plan: Plan, lengths: Sequence[int] = (), nus: np.ndarray | None = None
) -> list[str]:
    """What ``metricwrap check`` prints about ``reward.decompose``: per ν component, its exact
    per-step reward or why it has none; the discount mismatches; ``lengths``, the episode
    lengths check saw, against a mean's fixed L; the fitted polynomial ρ̂ beside exact
    components; and, from ``nus`` (ν of those episodes, ``(episodes, D)``), exact components
    whose per-step rewards differ by more than 100× in scale.

    Example:
        >>> from metricwrap.loader import load_plan
        >>> lines = describe_reward(load_plan("specs/reacher_fairness.yaml"))
        >>> lines[0].split(": ", 2)[2]
        '2 of 2 ν components exact — nothing is learned (no random fill, no reward fit; ρ̂ = ρ)'
        >>> for line in lines[1:]:
        ...     print(line)
          distance: exact, r_t = info.reward_dist, discount 0.99
          control: exact, r_t = info.reward_ctrl, discount 0.99
    """
    spec, metric, exact = plan.spec, plan.metric, plan.reward.exact
    length = fixed_length(spec.env)
    parts = decompositions(metric, length)
    applied = exact is not None
    out = [_decompose_head(plan, sum(d.decomposes for d in parts))]
    for name, d in zip(metric.names, parts):
        if d.decomposes:
            disc = "none (a sum)" if d.gamma == 1.0 else f"{d.gamma:g}"
            per = f" (L = {length})" if d.per_length else ""
            word = "exact" if applied else "decomposes"
            off = f", plus {d.offset:g} per episode" if d.offset else ""
            out.append(f"  {name}: {word}, r_t = {d.step_source()}{per}{off}, discount {disc}")
        else:
            out.append(f"  {name}: learned — {d.reason}")
    if applied:
        out += [f"  note: {n}" for n in exact.notes()]
        if exact.learns and spec.reward.aggregator.family == "polynomial":
            out.append(_polynomial_note(metric, nus))
        if nus is not None and lengths:
            out += _scale_warning(metric.names, parts, nus.mean(0), float(np.mean(lengths)))
        means = [n for n, d in zip(metric.names, parts) if d.decomposes and d.per_length]
        odd = sorted({n for n in lengths if n != length})
        if means and odd:
            out.append(
                f"  warning: {', '.join(means)} divide by L = {length}, but episodes here lasted "
                f"{', '.join(map(str, odd))} steps: a run stops at such an episode (set "
                "reward.decompose: learned)"
            )
    out += _diversity_note(plan)
    return out


def _polynomial_note(metric: Metric, nus: np.ndarray | None) -> str:
    """Beside exact components a fitted polynomial ρ̂ fits ∇ρ̂ too; the declared ρ is advised
    instead only where it has been tried: finite, with a finite gradient, at every episode's ν
    that check played (the known form starts there)."""
    note = (
        "  note: ρ̂ is a polynomial fitted over the exact components' ν and r_ψ's returns, so "
        "∇ρ̂ on the exact components is fitted, not ρ's: where they move together over "
        "episodes (time and distance of a drive) the fit cannot split their weights; "
    )
    if nus is not None and declared_rho_holds(metric, nus):
        return note + "reward.aggregator.family: known_form keeps the declared ρ"
    if nus is None:
        return note + "known_form (the declared ρ) is advised only once check has tried it"
    return note + (
        "reward.aggregator.family: known_form would keep the declared ρ, but ρ or its gradient "
        "is not finite at some of these episodes' ν (a root or a log at 0): keep polynomial"
    )


def declared_rho_holds(metric: Metric, nus: np.ndarray) -> bool:
    """Are ρ and ∇ρ finite at every row of ``nus`` ``(episodes, D)``, each read as a set's
    mean ν?

    Example:
        >>> from metricwrap.loader import load_plan_text
        >>> text = ("env: {id: CartPole-v1}\\nmetric: {components: {a: 'sum(reward)', "
        ...         "b: 'length()'}, aggregator: 'sqrt(max(a - 30, 0)) + b'}")
        >>> m = load_plan_text(text).metric
        >>> declared_rho_holds(m, np.array([[40.0, 40.0]]))
        True
        >>> declared_rho_holds(m, np.array([[20.0, 20.0]]))  # sqrt(max(·, 0))' at 0: infinite
        False
    """
    x = torch.tensor(np.asarray(nus, dtype=np.float64), requires_grad=True)
    value = metric.rho_torch(x)
    (grad,) = torch.autograd.grad(value.sum(), x)
    return bool(torch.isfinite(value).all() and torch.isfinite(grad).all())


def metric_warnings(metric: Metric, nus: np.ndarray, shaping: str | None = None) -> list[str]:
    """What check warns of in ν and ρ on its random episodes ``(episodes, D)``: a ρ that is the
    same on every episode (nothing to learn from; with ``shaping``, the plan's
    ``reward.shaping`` where it is on, what training does about it), a ν component of scale
    beyond 1e6, and components whose scales differ more than 100×; each with the field to
    change.

    Example:
        >>> from metricwrap.loader import load_plan_text
        >>> text = ("env: {id: CartPole-v1}\\nmetric: {components: {goal: 'max(obs[0] > 5)', "
        ...         "steps: 'length()'}, aggregator: 'goal'}")
        >>> m = load_plan_text(text).metric
        >>> [w[:48] for w in metric_warnings(m, np.array([[0.0, 20.0], [0.0, 9.0]]))]
        ['ρ is 0 on every one of the 2 random episodes: no']
    """
    out = []
    nus = np.asarray(nus, dtype=np.float64)
    per_episode = metric.rho(nus)
    if flat_rho(per_episode):
        then = (
            f"training gives the agent the env's own reward as exploration shaping while ρ "
            f"stays flat (reward.shaping: {shaping}), fading once an episode's ρ differs; a "
            "graded component in metric.components (e.g. the distance to the goal), weighed in "
            "metric.aggregator, is the surer way"
            if shaping is not None
            else "add a graded component to metric.components (e.g. the distance to the goal) "
            "and weigh it in metric.aggregator, or play more episodes (check --episodes)"
        )
        out.append(
            f"ρ is {per_episode[0]:.6g} on every one of the {len(nus)} random episodes: nothing "
            "tells a better policy from a worse one yet (a success indicator or a threshold "
            f"never reached) — {then}"
        )
    scale = np.abs(nus).max(axis=0)
    for name, v in zip(metric.names, scale):
        if v > SCALE_MOST:
            out.append(
                f"ν component {name} reaches {v:.3g} on random episodes: the reward fit and ρ̂ "
                f"lose precision beyond ~{SCALE_MOST:.0e} — scale it in its metric.components "
                "expression (divide by a constant, and multiply back in metric.aggregator), or "
                "lower the parameter that sets it (metric.params)"
            )
    typical = {n: float(np.abs(nus[:, i]).mean()) for i, n in enumerate(metric.names)}
    sized = {n: v for n, v in typical.items() if v > 0}
    if len(sized) > 1 and max(sized.values()) > 100 * min(sized.values()):
        sizes = ", ".join(f"{n} ~{v:.3g}" for n, v in sized.items())
        out.append(
            f"ν's components differ more than 100× in scale ({sizes}): r_ψ and ρ̂ fit them "
            "with one loss, so the small ones come out as noise — multiply components by "
            "constants in metric.components and divide them out in metric.aggregator"
        )
    return out


def _decompose_head(plan: Plan, k: int) -> str:
    """The first line: what ``reward.decompose`` did with the ``k`` components that decompose."""
    metric, exact = plan.metric, plan.reward.exact
    method, backend = plan.training.method, plan.training.backend
    if exact is not None:
        rest = (
            "nothing is learned (no random fill, no reward fit; ρ̂ = ρ)"
            if not exact.learns
            else f"r_ψ learns the other {metric.dim - k}"
        )
        return (
            f"reward.decompose: auto (train.method {method.name}): {k} of {metric.dim} ν "
            f"components exact — {rest}"
        )
    if plan.spec.reward.decompose == "learned":
        return (
            f"reward.decompose: learned: r_ψ learns every ν component ({k} of {metric.dim} "
            "would be exact under auto)"
        )
    if method.exact_rewards and not backend.rollouts:
        return (
            f"reward.decompose: auto needs the built-in ppo backend (agent.backend "
            f"{backend.name!r}): r_ψ learns every ν component ({k} of {metric.dim} would "
            "be exact)"
        )
    if not method.exact_rewards:
        return (
            f"reward.decompose: applies to train.method lr4gpm only (this spec: "
            f"{method.name}); {k} of {metric.dim} ν components decompose"
        )
    return f"reward.decompose: auto: no ν component decomposes; r_ψ learns all {metric.dim}"


def _diversity_note(plan: Plan) -> list[str]:
    """A note where ``reward.diversity`` has no effect: it is a distance between r_ψ's learned
    components (:mod:`metricwrap.reward.diversity`), 0 where r_ψ learns one.

    Example:
        >>> from metricwrap.loader import load_plan
        >>> (note,) = _diversity_note(load_plan("specs/driving.yaml"))
        >>> print(note[:60])
          note: r_ψ learns one component (lane): reward.diversity, a
        >>> _diversity_note(load_plan("specs/driving_hybrid.yaml"))
        []
    """
    spec = plan.spec
    if not issubclass(plan.training.method, LR4GPM) or plan.reward.learned_dim != 1:
        return []  # no learned reward (ppo, reinforce, nothing left to learn), or several
    if spec.reward.diversity.weight == 0:
        return []
    exact = plan.reward.exact
    which = plan.metric.names[exact.learned[0]] if exact is not None else "a single reward"
    return [
        f"  note: r_ψ learns one component ({which}): reward.diversity, a distance between "
        f"learned components, is 0, and its weight {spec.reward.diversity.weight:g} has no "
        "effect"
    ]


def _scale_warning(
    names: Sequence[str], parts: Sequence[Decomposition], nu_means: Sequence[float], steps: float
) -> list[str]:
    """A warning where exact per-step rewards (≈ |ν| / episode length) differ > 100× in scale:
    the built-in PPO's critic fits every component with one summed squared error, so the small
    ones — and Ĵ = V(s_0) with them, where ∇ρ is taken — come out as noise."""
    scale = {
        n: abs(float(v)) / max(steps, 1.0)
        for n, d, v in zip(names, parts, nu_means)
        if d.decomposes and abs(float(v)) > 0
    }
    if len(scale) < 2 or max(scale.values()) <= 100 * min(scale.values()):
        return []
    sizes = ", ".join(f"{n} ~{v:.2g}" for n, v in scale.items())
    return [
        f"  warning: the exact per-step rewards differ more than 100× in scale ({sizes} per "
        "step): the critic fits all of them with one summed squared error, so the small ones "
        "are fitted poorly; multiply components by constants and divide them out in "
        "metric.aggregator (as specs/iroko_exact.yaml does)"
    ]
