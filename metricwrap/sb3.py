"""The true metric in Stable-Baselines3's logs: a callback for an env made by ``metricwrap.wrap``.

SB3's ``rollout/ep_rew_mean`` is the mean return of the reward the agent is trained on — the
learned one, whose scale says nothing about the declared metric. The wrapper puts each finished
episode's true ν and the running ρ in ``info["metric"]`` (:class:`~metricwrap.wrappers.env.
MetricReward`); :class:`MetricCallback` logs them to SB3's logger (stdout, CSV, TensorBoard):

- ``metric/rho``: the running ρ(mean ν) over the n_η·k latest finished episodes;
- ``metric/nu/<name>``: each ν component, averaged over the episodes of the rollout;
- ``metric/refits`` and the last reward fit's statistics (``reward/fit``, ``reward/heldout``,
  … as the fit returns them).

Stable-Baselines3 is imported here only (the ``test`` extra installs it); ``import metricwrap``
never imports this module.

Example::

    from stable_baselines3 import PPO
    import gymnasium as gym, metricwrap
    from metricwrap.sb3 import MetricCallback

    env = metricwrap.wrap(gym.make("Pendulum-v1"), "specs/pendulum_upright.yaml")
    PPO("MlpPolicy", env, tensorboard_log="runs").learn(50_000, callback=MetricCallback())
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

try:
    from stable_baselines3.common.callbacks import BaseCallback
except ImportError as err:  # pragma: no cover - the extra is not installed
    raise ImportError(
        "metricwrap.sb3 needs stable-baselines3: pip install stable-baselines3 "
        "(or metricwrap's test extra)"
    ) from err


def metric_records(info: Mapping[str, Any]) -> dict[str, float]:
    """The logger's entries of one episode's ``info["metric"]`` (empty if it has none).

    Example:
        >>> metric_records({"metric": {"nu": {"up": 0.5}, "rho": 0.25, "refits": 3,
        ...                            "fit": {"reward/fit": 0.125}}})
        {'metric/rho': 0.25, 'metric/refits': 3.0, 'metric/nu/up': 0.5, 'reward/fit': 0.125}
    """
    metric = info.get("metric")
    if metric is None:
        return {}
    out = {"metric/rho": float(metric["rho"]), "metric/refits": float(metric["refits"])}
    out.update({f"metric/nu/{name}": float(v) for name, v in metric["nu"].items()})
    out.update({key: float(v) for key, v in metric["fit"].items()})
    return out


class MetricCallback(BaseCallback):
    """Log the true metric of a wrapped env's finished episodes to SB3's logger.

    ``metric/nu/<name>`` is averaged over the episodes that finished since the logger last
    wrote (``record_mean``); ``metric/rho``, ``metric/refits`` and the fit statistics are the
    latest values (they are running or per-refit figures already).
    """

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            for key, value in metric_records(info).items():
                if key.startswith("metric/nu/"):
                    self.logger.record_mean(key, value)
                else:
                    self.logger.record(key, value)
        return True
