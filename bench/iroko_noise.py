"""What a policy's own noise costs on Iroko: state-independent policies that draw every host's
rate each interval from N(μ, σ) clipped to [0.001, 1] — what the built-in PPO's clipped
Gaussian does with a state-independent mean — scored with `make run`'s metric and evaluation
protocol (5 sets of n_η = 10 fresh episodes, stochastic actions, as every run is evaluated).

    .venv/bin/python -m bench.iroko_noise

The delay of the fat-tree is flat (its fixed per-path part) until a link saturates and jumps
past it; random rates saturate links early, so the best μ under noise σ is lower and scores
less than a constant rate. σ = 0 is the constant-rate policy. Result:
``bench/results/iroko_noise.md``.
"""

from __future__ import annotations

import argparse

import numpy as np

from bench.compare import ROOT, header
from bench.iroko_tuned import controller_score
from metricwrap.envs.iroko import Controller

SPEC = "specs/iroko_learned.yaml"  # make run's spec when this table was made
RESULT = ROOT / "bench/results/iroko_noise.md"
MEANS = (0.05, 0.1, 0.15, 0.2, 0.25)
SIGMAS = (0.0, 0.05, 0.1, 0.2)


class NoisyRate(Controller):
    """Every host at clip(N(μ, σ), low, 1), drawn afresh each interval."""

    def __init__(self, mean: float, sigma: float, seed: int) -> None:
        self.mean, self.sigma = mean, sigma
        self.rng = np.random.default_rng(seed)

    def act(self, env) -> np.ndarray:
        rates = self.mean + self.sigma * self.rng.standard_normal(env.num_hosts)
        low = float(env.action_space.low[0])
        return np.clip(rates, low, 1.0).astype(np.float32)


def scores(seed: int = 777) -> dict[tuple[float, float], tuple[float, float]]:
    """(μ, σ) → (metric, its standard error) under `make run`'s protocol."""
    return {
        (mean, sigma): controller_score(SPEC, NoisyRate(mean, sigma, seed), seed)
        for sigma in SIGMAS
        for mean in MEANS
    }


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    table = scores()
    lines = header(
        "Iroko fat-tree: the metric of state-independent noisy rates",
        ".venv/bin/python -m bench.iroko_noise",
    )
    lines += [
        f"Spec `{SPEC}` (LR4GPM, both components learned): log(Mbit/s) − log(ms), the mean "
        "over 5 sets of n_η = 10 fresh episodes (stochastic actions). Each host's rate is "
        "drawn every interval from N(μ, σ) clipped to [0.001, 1]; σ = 0 is a constant rate. "
        "Mean ± s.e. over the sets.",
        "",
        "| σ \\ μ | " + " | ".join(f"{m:g}" for m in MEANS) + " |",
        "|---|" + "---:|" * len(MEANS),
    ]
    for sigma in SIGMAS:
        cells = [f"{table[(m, sigma)][0]:.3f} ± {table[(m, sigma)][1]:.3f}" for m in MEANS]
        best = max(MEANS, key=lambda m: table[(m, sigma)][0])
        cells[MEANS.index(best)] = f"**{cells[MEANS.index(best)]}**"
        lines.append(f"| {sigma:g} | " + " | ".join(cells) + " |")
    RESULT.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
