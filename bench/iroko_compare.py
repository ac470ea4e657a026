"""Iroko (fat-tree): `lr4gpm` vs `ppo` on Iroko's engineered reward vs the reference
controllers, on the paper's metric log(throughput) − log(delay), at equal total env steps.

    .venv/bin/python -m bench.iroko_compare --seeds 3 --steps 200000

Runs are resumable (re-running skips finished ones). The reference controllers know the
flows; they are scored with the same metric and protocol (5 sets of n_η fresh episodes).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bench.compare import ROOT, Method, header, plot_grouped, run_matrix, table
from metricwrap.data.runner import EnvRunner, StepCounter
from metricwrap.envs import make_vector_env
from metricwrap.envs.iroko import (
    AIMDController,
    DCTCPController,
    MaxMinFairController,
    OracleController,
    ProportionalFairController,
    UniformController,
)
from metricwrap.evaluation import evaluate
from metricwrap.loader import load_spec, resolve

SPEC = "specs/iroko_paper.yaml"


class ControllerPolicy:
    """A reference controller seen as a policy: it reads the (single) env's flows."""

    def __init__(self, controller, runner: EnvRunner):
        self.controller, self.runner = controller, runner
        self.env = runner.envs.envs[0].unwrapped

    def act(self, obs: np.ndarray) -> np.ndarray:
        if self.runner.episode_start[0]:
            self.controller.reset(self.env)
        return self.controller.act(self.env)[None]


def reference_scores(seed: int = 777) -> dict[str, tuple[float, float]]:
    spec = load_spec(ROOT / SPEC, {"env.num_envs": 1})
    metric = resolve(spec).metric
    out = {}
    for name, ctrl in [
        ("oracle (max metric, knows flows)", OracleController(delta=1.0)),
        ("proportional fair", ProportionalFairController()),
        ("max-min fair", MaxMinFairController()),
        ("AIMD (TCP-like)", AIMDController()),
        ("DCTCP-like (RFC 8257)", DCTCPController()),
        ("uniform full rate", UniformController()),
    ]:
        runner = EnvRunner(make_vector_env(spec.env), StepCounter(), metric.info_keys)
        ev = evaluate(
            ControllerPolicy(ctrl, runner), runner, metric, spec.train.eval_sets, "eval", seed
        )
        out[name] = (ev.score, ev.stderr)
        runner.envs.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--out", type=Path, default=ROOT / "bench/runs/iroko")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    methods = [
        Method("lr4gpm", SPEC),
        Method("ppo (Iroko's engineered reward, ω=1)", SPEC, ("train.method=ppo",)),
        Method("single_reward", SPEC, ("train.method=single_reward",)),
        Method("reinforce", SPEC, ("train.method=reinforce",)),
    ]
    grouped = run_matrix(methods, list(range(args.seeds)), args.steps, args.out, args.workers)
    refs = reference_scores()
    plot = ROOT / "bench/results/iroko_comparison.png"
    plot_grouped(
        grouped,
        plot,
        "Iroko fat-tree: log(throughput) − log(delay)",
        {k.split(" (")[0]: v for k, (v, _) in refs.items()},
    )
    lines = header(
        "Iroko fat-tree: LR4GPM vs PPO on the engineered reward vs reference controllers",
        f".venv/bin/python -m bench.iroko_compare --seeds {args.seeds} --steps {args.steps}",
    )
    lines += [
        f"Spec `{SPEC}` (fluid simulation of Iroko's fat-tree, stag_prob_0_2_3 traffic, "
        "10 s episodes); metric log(Mbit/s) − log(ms), evaluated as the mean over 5 sets of "
        "n_η = 10 fresh episodes; every env step the method used is counted (random fill, "
        "training and candidate rollouts, candidate evaluations).",
        "",
    ]
    lines += table(grouped)
    lines += [
        "",
        "Reference controllers (same metric and protocol; they know the flows):",
        "",
        "| controller | metric (± s.e.) |",
        "|---|---:|",
    ]
    lines += [f"| {k} | {v:.4f} ± {se:.4f} |" for k, (v, se) in refs.items()]
    lines += ["", f"![curves]({plot.name})", ""]
    out = ROOT / "bench/results/iroko_comparison.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
