"""m PPO updates as one computation: the candidates of LR4GPM's optimistic update.

Each candidate is a clone of one policy, updated on its own half-window of the last rollout
(``outer.candidate_data: rollout``). Updated one after another, m candidates cost m × the
update's minibatch steps, each a few dozen small torch calls whose fixed costs, at a 64×64 MLP
and a minibatch of 128, are as large as their arithmetic. Here their parameters are stacked
``(m, ...)`` and every minibatch step is taken for all m at once: one autograd graph and one
loss, each candidate's gradient clipped by its own norm, one Adam call over every candidate's
slices. The candidates' updates take about half their sequential time
(``bench/results/wall_time.md``).

What each candidate computes is its own sequential update's, step for step and bit for bit
(a test pins it):

* its minibatch order, ``randperm`` from its own generator at each epoch, as
  :func:`~metricwrap.agents.ppo.update.minibatch_epochs` draws it;
* its loss, eq. ePPO's clipped surrogate − c_e·entropy + c_v·Σ_d mean_t (V_φ,d − G_d)², on
  its own minibatch: the actor's own head (`Actor.head`) on the stacked network outputs, every
  reduction over one candidate's rows;
* the linear layers' products per candidate (`_SlicedLinear`), so that each is the very
  ``mm`` an unstacked ``nn.Linear`` makes and sums in its order — a stacked ``bmm`` sums some
  entries in another order (one unit in the last place; measured, not kept);
* its gradient clipped as ``clip_grad_norm_`` clips it: g ← g · min(1, c / (‖g‖₂ + 10⁻⁶)),
  ‖g‖₂ over the actor's (or the critic's) parameters of that candidate alone;
* Adam's update, elementwise, on its own slice of the stacked moments.

`stackable` says where the stacked path applies; elsewhere `update_each` updates one
candidate after another.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import torch
from torch import nn
from torch.optim.adam import adam

from ..networks import MLP, Actor
from .update import Batch

if TYPE_CHECKING:
    from ..protocol import RhoHat
    from ..rollout import Rollout
    from .config import PPOConfig


class Candidate(Protocol):
    """What the stack reads and writes of an agent (the built-in ppo's `PPOAgent`)."""

    config: PPOConfig
    actor: nn.Module
    critic: nn.Module
    actor_optimizer: torch.optim.Optimizer
    critic_optimizer: torch.optim.Optimizer
    generator: torch.Generator

    def update(self, rollout: Rollout, rewards: torch.Tensor, rho_hat: RhoHat) -> dict: ...

    def batch(self, rollout: Rollout, rewards: torch.Tensor, rho_hat: RhoHat) -> tuple: ...

    def after_update(
        self, rollout: Rollout, batch: Batch, stats: list, rho_of_j: float
    ) -> dict: ...


def stackable(agents: list[Candidate], rollouts: list[Rollout]) -> bool:
    """Whether `agents` can take their updates on `rollouts` stacked: two or more of one class
    and config, rollouts of one size, no early stop on the KL (its stop differs per
    candidate), one log-probability per sample (not ``per_agent``), the actor an unshared
    `Actor` and the critic an `MLP`, and Adam at one step count."""
    if len(agents) < 2:
        return False
    first, cfg = agents[0], agents[0].config
    sizes = {(r.num_steps, r.num_envs) for r in rollouts}
    return (
        len(sizes) == 1
        and all(type(a) is type(first) and a.config == cfg for a in agents)
        and cfg.target_kl is None
        and not cfg.per_agent
        and type(first.actor) is Actor
        and first.actor.blocks is None
        and type(first.critic) is MLP
        and len({_adam_steps(a) for a in agents}) == 1
    )


def update_each(
    agents: list[Candidate],
    rollouts: list[Rollout],
    rewards: list[torch.Tensor],
    rho_hat: RhoHat,
) -> list[dict[str, float]]:
    """Each agent's `PPOAgent.update` on its rollout and rewards: stacked where `stackable`,
    else one after another. Returns each update's diagnostics."""
    if not stackable(agents, rollouts):
        return [a.update(ro, r, rho_hat) for a, ro, r in zip(agents, rollouts, rewards)]
    prepared = [a.batch(ro, r, rho_hat) for a, ro, r in zip(agents, rollouts, rewards)]
    batches = [b for b, _ in prepared]
    stats = _Stack(agents).epochs(batches)
    return [
        a.after_update(ro, b, s, rho_of_j)
        for a, ro, (b, rho_of_j), s in zip(agents, rollouts, prepared, stats)
    ]


def _adam_steps(agent: Candidate) -> tuple[float, ...]:
    """The step count of each parameter's Adam state (0 where it has none yet)."""
    counts = []
    for opt in (agent.actor_optimizer, agent.critic_optimizer):
        for group in opt.param_groups:
            for p in group["params"]:
                step = opt.state.get(p, {}).get("step")
                counts.append(0.0 if step is None else float(step))
    return tuple(counts)


class _SlicedLinear(torch.autograd.Function):
    """y_k = x_k W_kᵀ + b_k for each candidate k of stacked ``(m, rows, in)`` inputs, with the
    gradients an unstacked ``nn.Linear`` computes, product by product: ∂W_k = g_kᵀ x_k,
    ∂x_k = g_k W_k, ∂b_k = Σ_rows g_k."""

    @staticmethod
    def forward(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        return torch.stack([nn.functional.linear(*xwb) for xwb in zip(x, weight, bias)])

    @staticmethod
    def setup_context(ctx, inputs, output) -> None:
        x, weight, _ = inputs
        ctx.save_for_backward(x, weight)

    @staticmethod
    def backward(ctx, g: torch.Tensor):
        x, weight = ctx.saved_tensors
        grad_x = None
        if ctx.needs_input_grad[0]:
            grad_x = torch.stack([g_k.mm(w_k) for g_k, w_k in zip(g, weight)])
        grad_w = torch.stack([g_k.t().mm(x_k) for g_k, x_k in zip(g, x)])
        return grad_x, grad_w, torch.stack([g_k.sum(0) for g_k in g])


def _mlp(mlp: MLP, params: dict[str, torch.Tensor], prefix: str, x: torch.Tensor) -> torch.Tensor:
    """`mlp`'s forward on stacked inputs ``(m, rows, in)`` with stacked `params` (named as in
    `mlp`, after `prefix`)."""
    for i, layer in enumerate(mlp):
        if isinstance(layer, nn.Linear):
            x = _SlicedLinear.apply(x, params[f"{prefix}{i}.weight"], params[f"{prefix}{i}.bias"])
        else:
            x = layer(x)  # the activation, elementwise
    return x


class _StackedAdam:
    """One network's parameters stacked over the agents ``(m, ...)`` with their Adam moments,
    stepped with the agents' own optimiser settings and groups. Adam steps each candidate's
    slice as its own tensor: the fused kernel's vector blocks start at each tensor's first
    element, so a slice is updated exactly as the candidate's own parameter is."""

    def __init__(self, owns: list[tuple[nn.Module, torch.optim.Optimizer]]) -> None:
        self.owns = owns
        own_params = [dict(module.named_parameters()) for module, _ in owns]
        first = own_params[0]
        self.names = [n for n in first if first[n].requires_grad]  # Adam skips the rest
        self.params = {
            n: torch.stack([p[n].detach() for p in own_params]).requires_grad_(
                first[n].requires_grad
            )
            for n in first
        }
        m = len(owns)
        # Adam's state per name: the stacked moments and each slice's step (zeros and 0 where
        # the agents have none yet: what torch.optim.Adam starts a parameter with)
        self.state: dict[str, dict] = {}
        for n in self.names:
            states = [opt.state.get(p[n]) for p, (_, opt) in zip(own_params, owns)]
            if states[0]:
                moments = [
                    torch.stack([s[key] for s in states]) for key in ("exp_avg", "exp_avg_sq")
                ]
                steps = [s["step"].clone() for s in states]
            else:
                moments = [torch.zeros_like(self.params[n]) for _ in range(2)]
                steps = [torch.tensor(0.0) for _ in range(m)]
            self.state[n] = {"exp_avg": moments[0], "exp_avg_sq": moments[1], "steps": steps}
        # per group: its settings and the (name, candidate) of each slice, with the slices'
        # parameter and moment views (fixed for the update)
        module, optimizer = owns[0]
        name_of = {id(p): n for n, p in module.named_parameters()}
        self.groups = []
        for g in optimizer.param_groups:
            keys = [(name_of[id(p)], k) for p in g["params"] if p.requires_grad for k in range(m)]
            views = [
                [self.params[n][k] for n, k in keys],
                [self.state[n]["exp_avg"][k] for n, k in keys],
                [self.state[n]["exp_avg_sq"][k] for n, k in keys],
                [self.state[n]["steps"][k] for n, k in keys],
            ]
            self.groups.append(({k: v for k, v in g.items() if k != "params"}, keys, views))

    def zero_grad(self) -> None:
        for p in self.params.values():
            p.grad = None

    @torch.no_grad()
    def step(self, max_norm: float) -> None:
        """Each candidate's gradient clipped by its own norm, then Adam on every slice."""
        _clip_each([self.params[n].grad for n in self.names], max_norm)
        for settings, keys, (params, exp_avgs, exp_avg_sqs, steps) in self.groups:
            if not keys:
                continue
            adam(
                params,
                [self.params[n].grad[k] for n, k in keys],
                exp_avgs,
                exp_avg_sqs,
                [],
                steps,
                foreach=settings["foreach"],
                capturable=settings["capturable"],
                differentiable=settings["differentiable"],
                fused=settings["fused"],
                decoupled_weight_decay=settings["decoupled_weight_decay"],
                amsgrad=settings["amsgrad"],
                beta1=settings["betas"][0],
                beta2=settings["betas"][1],
                lr=settings["lr"],
                weight_decay=settings["weight_decay"],
                eps=settings["eps"],
                maximize=settings["maximize"],
            )

    @torch.no_grad()
    def write_back(self) -> None:
        """Every agent's parameters and Adam state from its slice."""
        for k, (module, optimizer) in enumerate(self.owns):
            params = dict(module.named_parameters())
            for n in self.params:
                params[n].copy_(self.params[n][k])
            for n in self.names:
                state = self.state[n]
                optimizer.state[params[n]] = {
                    "step": state["steps"][k],
                    "exp_avg": state["exp_avg"][k].clone(),
                    "exp_avg_sq": state["exp_avg_sq"][k].clone(),
                }


class _Stack:
    """The agents' actor and critic stacked (`_StackedAdam` each); `epochs` runs the update
    and writes every candidate's parameters and Adam state back."""

    def __init__(self, agents: list[Candidate]) -> None:
        self.agents = agents
        first = agents[0]
        self.cfg = first.config
        self.actor, self.critic = first.actor, first.critic
        self.actor_part = _StackedAdam([(a.actor, a.actor_optimizer) for a in agents])
        self.critic_part = _StackedAdam([(a.critic, a.critic_optimizer) for a in agents])

    def epochs(self, batches: list[Batch]) -> list[list[torch.Tensor]]:
        """``update_epochs`` passes over each agent's batch, every minibatch step taken for all
        agents at once; each agent's steps' (policy loss, value loss, entropy, approx KL, clip
        fraction) ``(5,)``, as `minibatch_epochs` returns them."""
        cfg, m = self.cfg, len(self.agents)
        stacked = Batch(*(torch.stack(list(t)) for t in zip(*(_fields(b) for b in batches))))
        B = stacked.obs.shape[1]
        rows = torch.arange(m).unsqueeze(1)
        parts = (self.actor_part, self.critic_part)
        stats: list[torch.Tensor] = []  # (m, 5) per step
        for _ in range(cfg.update_epochs):
            orders = torch.stack([torch.randperm(B, generator=a.generator) for a in self.agents])
            for start in range(0, B, cfg.minibatch_size):
                idx = (rows, orders[:, start : start + cfg.minibatch_size])
                loss, terms = self._loss(
                    stacked.obs[idx],
                    stacked.actions[idx],
                    stacked.logprobs[idx],
                    stacked.advantages[idx],
                    stacked.returns[idx],
                )
                for part in parts:
                    part.zero_grad()
                loss.sum().backward()  # the candidates share no parameter: each its own gradient
                for part in parts:
                    part.step(cfg.max_grad_norm)
                stats.append(terms)
        for part in parts:
            part.write_back()
        return [[s[k] for s in stats] for k in range(m)]

    def _loss(self, obs, actions, old_logprobs, adv, returns):
        """Each candidate's PPO loss ``(m,)`` on its minibatch (every input ``(m, rows, ...)``)
        and its (policy loss, value loss, entropy, approx KL, clip fraction) ``(m, 5)`` —
        `minibatch_epochs`' and `_step`'s, term by term, each reduced over rows (axis 1)."""
        cfg = self.cfg
        actor_params, critic_params = self.actor_part.params, self.critic_part.params
        log_std = actor_params.get("log_std")
        logprob, entropy = self.actor.head(
            _mlp(self.actor.net, actor_params, "net.", obs),
            actions,
            None if log_std is None else log_std.unsqueeze(1),
        )
        log_ratio = logprob - old_logprobs
        ratio = log_ratio.exp()  # ω_t(θ) = π_θ(a|s) / π_θ̄(a|s)
        with torch.no_grad():
            approx_kl = ((ratio - 1) - log_ratio).mean(1)  # k3 estimator of KL(old‖new)
            clipped = ((ratio - 1).abs() > cfg.clip_coef).float().mean(1)
        if cfg.norm_adv and adv.shape[1] > 1:
            adv = (adv - adv.mean(1, keepdim=True)) / (adv.std(1, keepdim=True) + 1e-8)
        # eq. ePPO, as `clipped_surrogate` computes it, per candidate
        bounded = ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)
        policy_loss = torch.max(-adv * ratio, -adv * bounded).mean(1)
        entropy = entropy.mean(1)
        # eq. l2critic, componentwise and summed: Σ_d mean_t (V_φ,d(s_t) − G_t,d)²
        values = _mlp(self.critic, critic_params, "", obs)
        value_loss = (values - returns).square().mean(1).sum(-1)
        loss = policy_loss - cfg.ent_coef * entropy + cfg.vf_coef * value_loss
        with torch.no_grad():
            terms = torch.stack([policy_loss, value_loss, entropy, approx_kl, clipped], 1)
        return loss, terms


def _fields(batch: Batch) -> tuple[torch.Tensor, ...]:
    return (batch.obs, batch.actions, batch.logprobs, batch.advantages, batch.returns)


@torch.no_grad()
def _clip_each(grads: list[torch.Tensor], max_norm: float) -> None:
    """``clip_grad_norm_`` per candidate: the stacked gradients ``(m, ...)`` scaled, slice k
    by min(1, c / (‖g_k‖₂ + 10⁻⁶)), ‖g_k‖₂ the norm of slice k's per-tensor norms — the
    foreach norms and product ``clip_grad_norm_`` takes, over every slice at once."""
    m = grads[0].shape[0]
    slices = [g[k] for k in range(m) for g in grads]  # candidate-major
    norms = torch.stack(torch._foreach_norm(slices)).view(m, len(grads))
    total = torch.stack([torch.linalg.vector_norm(row) for row in norms])
    coef = torch.clamp(max_norm / (total + 1e-6), max=1.0)
    torch._foreach_mul_(slices, [c for c in coef for _ in grads])
