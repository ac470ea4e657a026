"""What a user sees during a run: one line in ``log.txt`` per evaluation (iteration, env steps
by phase, metric ± s.e., the reward fit's held-out error), the same line on the console when
it is not a terminal (a live bar is unreadable in a log file or a CI job), and a warning with
what to change when the reward fit does worse on new episodes than predicting their mean, or
when ρ is the same on every set it fits (nothing to learn from); and where LR4GPM's exploration
shaping is on (``reward.shaping``), a line when it starts and one when it starts to fade.

``reward/heldout`` is the fit's error on sets of episodes no gradient step has seen, in units
of the spread of the sets' true scores: 1 is no better than predicting every set's mean score.

Example:
    >>> import io
    >>> from rich.console import Console
    >>> class Dir:
    ...     def log(self, line): print("log:", line)
    >>> report = RunReport(Dir(), Console(file=io.StringIO()), show=True)
    >>> report.plain, heldout_warning(3.2)[:46]
    (True, 'the reward fit does worse on new episodes than')
"""

from __future__ import annotations

import math
from typing import Any

from ..data.runner import METHOD_PHASES


def heldout_warning(heldout: float, decompose: str = "auto") -> str:
    """The warning for a held-out error above 1, naming what to change."""
    exact = (
        ", or reward.decompose: auto where ν's components are sums of per-step terms"
        if decompose == "learned"
        else ""
    )
    return (
        f"the reward fit does worse on new episodes than predicting their mean "
        f"(reward/heldout {heldout:.3g} > 1): r_ψ's returns do not carry the metric yet — more "
        "episodes per fit (outer.replay_capacity, outer.new_trajectories), fewer reward.updates "
        f"or a smaller reward.hidden_sizes against overfitting, or reward.fit_loss: rrd{exact}"
    )


FLAT_WARNING = (
    "ρ is the same on every set of episodes in 𝔅: the reward fit has nothing to tell apart (a "
    "success indicator or a threshold no episode has reached) — add a graded component to "
    "metric.components (e.g. the distance to the goal) and weigh it in metric.aggregator"
)


SHAPING_ON = (
    "shaping: ρ is the same on every episode of the random fill, so the agent's reward also "
    "carries the env's own reward (reward.shaping: {shaping}) at weight 1 until an episode does "
    "better than the random ones, then 1 less the share of 𝔅's episodes that do. "
    "reward.shaping: none turns it off"
)
SHAPING_FADE = (
    "shaping: an episode beat the random ones' ρ at {steps:,} env steps; the shaping weight "
    "fades from here as more do"
)


class RunReport:
    """The run's lines to ``log.txt`` (``rd.log``) and, with ``show``, to ``console``."""

    def __init__(self, rd: Any, console: Any, show: bool):
        self.rd, self.console, self.show = rd, console, show
        #: one plain line per evaluation instead of the live bar (the console is no terminal)
        self.plain = show and not console.is_terminal
        self.heldout = math.nan  # the latest fit's held-out error
        self.flat = False  # the latest fit found ρ the same on every set
        self.shaping: float | None = None  # the shaping weight β, where shaping is on
        self.warned: set[str] = set()

    def say(self, line: str) -> None:
        self.rd.log(line)
        if self.show:
            self.console.print(line, highlight=False, markup=False, soft_wrap=True)

    def iteration(self, stats: dict[str, Any]) -> None:
        """Take in one iteration's stats (the reward fit's held-out error, if it fitted)."""
        heldout = stats.get("reward/heldout")
        if heldout is not None:
            self.heldout, self.flat = float(heldout), bool(stats.get("reward/flat"))
        beta = stats.get("reward/shaping")
        if beta is not None:
            self.shaping = float(beta)

    def shaping_started(self, spec: Any) -> None:
        """The line that says the shaping term is on (once, at the first iteration)."""
        self._once("shaping", SHAPING_ON.format(shaping=spec.reward.shaping), "")

    def shaping_fades(self, steps: int) -> None:
        self._once("shaping_fade", SHAPING_FADE.format(steps=steps), "")

    def evaluation(self, trainer: Any) -> None:
        """The evaluation line, and the fit warning the first time the fit is off."""
        c, ev = trainer.counter, trainer.last_eval
        phases = ", ".join(f"{p} {c[p]:,}" for p in METHOD_PHASES if c[p])
        line = (
            f"eval: iteration {trainer.iteration}, env steps {c.method:,} ({phases or 'none'}; "
            f"+ {c['eval']:,} evaluation), metric {ev.get('metric', math.nan):.6g} ± "
            f"{ev.get('metric_se', math.nan):.3g}"
        )
        if math.isfinite(self.heldout):
            line += f", reward fit held-out {self.heldout:.3g}"
        self.rd.log(line)
        if self.plain:
            self.console.print(line, highlight=False, markup=False, soft_wrap=True)
        if self.flat and self.shaping is None:
            self._once("flat", FLAT_WARNING)
        elif self.heldout > 1:
            decompose = trainer.spec.reward.decompose
            self._once("heldout", heldout_warning(self.heldout, decompose))

    def _once(self, kind: str, line: str, prefix: str = "warning: ") -> None:
        if kind not in self.warned:
            self.warned.add(kind)
            self.say(f"{prefix}{line}")
