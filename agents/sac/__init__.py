"""The built-in SAC backend (``agent.backend: sac``): an off-policy learner for declared metrics.

- `config`: `SACConfig`, the ``agent.params`` it takes (the SAC literature's defaults);
- `networks`: the tanh-squashed Gaussian actor (acting in numpy on views of its weights) and
  the twin vector critics as one batched network;
- `replay`: `TransitionReplay`, what a reward source reads, so rewards are taken at update time;
- `update`: the critics' targets and the losses on tensors;
- `agent`: `SACAgent` — act, learn, clone and checkpoint.

Its agents do not keep rollouts (``rollouts=False``): LR4GPM gives them fresh candidate
rollouts, and by default no candidates at all (``outer.candidates: 0``, stated here as the
backend's default for the outer loop); the reward fit and 𝔅 take every episode the inner loop
finishes.
"""

from ..protocol import Backend
from .agent import SACAgent
from .config import SACConfig

BACKEND = Backend(
    name="sac",
    config_model=SACConfig,
    factory=SACAgent,
    supports_vector_critic=True,
    description="Soft actor-critic with twin D-output critics, rewards re-labelled at update "
    "time (built in)",
    discount=lambda config: config.gamma,
    rollout_steps=lambda config: config.steps_per_learn,
    exact_rewards=True,
    outer_defaults=(("candidates", 0),),
)

__all__ = ["BACKEND", "SACAgent", "SACConfig"]
