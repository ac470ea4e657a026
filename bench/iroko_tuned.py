"""Iroko (fat-tree) at the tuned settings: which policy over bounded actions, which action
mode, and LR4GPM against PPO on Iroko's engineered reward — each a list of `metricwrap train`
runs at equal total env steps (resumable: finished runs are kept).

    .venv/bin/python -m bench.iroko_tuned --study distributions --seeds 3 --steps 60000
    .venv/bin/python -m bench.iroko_tuned --study main --seeds 3
    .venv/bin/python -m bench.iroko_tuned --study decompose --seeds 3
    .venv/bin/python -m bench.iroko_tuned --study shared --seeds 3

``distributions``: PPO on the engineered reward in Iroko's own action mode (absolute rates in
[0.001, 1], finite asymmetric bounds) with each policy of ``agent.params.distribution`` —
the measurement behind ``FINITE_ASYMMETRIC_DEFAULT`` in ``agents/ppo.py``.
``main``: ``specs/iroko_log.yaml`` (Iroko on log-scale rates) for LR4GPM and for PPO on the
engineered reward (ω = 1; ``omega``: ω = 0.25), the constant-rate policies scored with
the same protocol beside them.
``shared``: ``make run`` before per-host credit (``specs/iroko_shared.yaml``: one actor shared by
every host, on ``observation: hosts``) for the exact gradient, for LR4GPM with r_ψ learning
every component (metricwrap's default selection), for LR4GPM on the catalog's form of the
metric (``reward.decompose: auto``: throughput exact, r_ψ learns the delay) and for PPO on
Iroko's engineered reward (ω = 1 and 0.25), every method on the same env options and policy;
fresh episodes of every run scored on make run's form of the metric.
``decompose``: ``specs/iroko_learned.yaml`` (r_ψ learns both ν
components) against
``specs/iroko_hybrid.yaml`` (the same metric, throughput written as a mean of per-step
rates: ``reward.decompose: auto`` makes it exact, r_ψ learns the delay) and against
``make run`` with metricwrap's default selection (a race within 20 % of the steps, the
winner's episodes reused, every episode into 𝔅).
Results: ``bench/results/iroko_tuned_<study>.md``; runs under ``bench/runs/iroko_tuned/``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bench.compare import (
    ROOT,
    Method,
    env_steps,
    final_metrics,
    finished,
    header,
    plot_grouped,
    run_matrix,
    table,
)
from metricwrap.envs.iroko import AIMDController, Controller, DCTCPController
from metricwrap.evaluation import evaluate
from metricwrap.loader import load_spec, resolve

SPEC = "specs/iroko_log.yaml"
PAPER_SPEC = "specs/iroko_paper.yaml"
MAIN_SPEC = "specs/iroko_learned.yaml"  # make run's spec when these studies ran
HYBRID_SPEC = "specs/iroko_hybrid.yaml"  # the same, throughput written to decompose
# metricwrap's default selection (issue 13), which specs/iroko_learned.yaml sets back to the paper's
DEFAULT_SELECTION = (
    "outer.selection_budget=0.2",
    "outer.selection_reuse=true",
    "outer.candidate_episodes=true",
)
RUN_SPEC = "specs/iroko_shared.yaml"  # make run before per-host credit, these studies' base
# r_ψ learns every component, candidates race within 20 % of the steps (metricwrap's defaults)
LEARNED_DEFAULT = (
    "reward.decompose=learned",
    "outer.candidates=8",
    "outer.selection_budget=0.2",
    "outer.selection_reuse=true",
)
# the catalog's form of the metric (the delay a ratio of sums, which does not decompose):
# reward.decompose auto makes the throughput exact and r_ψ learns the delay (item 4)
HYBRID_METRIC = (
    'metric.components={throughput: "8e-6 * mean(info.bytes_delivered / info.interval_s)", '
    'delay: "1000 * sum(info.delay_bytes) / max(sum(info.bytes_delivered), 1)"}',
    "metric.aggregator=log(throughput) - delta * log(delay)",
    *LEARNED_DEFAULT[1:],
)
# the distribution study: the paper's spec with the actor's learning rate of the tuned one
DIST_BASE = ("train.method=ppo", "agent.params.learning_rate=0.0003")


class ConstantRate(Controller):
    """Every host at one rate (a state-independent policy)."""

    def __init__(self, rate: float) -> None:
        self.rate = rate

    def act(self, env) -> np.ndarray:
        return np.full(env.num_hosts, self.rate, np.float32)


def controller_score(spec_file: str, controller: Controller, seed: int) -> tuple[float, float]:
    """(metric, its s.e.) of a controller under a spec's metric and evaluation protocol."""
    from bench.iroko_compare import ControllerPolicy
    from metricwrap.data.runner import EnvRunner, StepCounter
    from metricwrap.envs import make_vector_env

    spec = load_spec(ROOT / spec_file, {"env.num_envs": 1})
    metric = resolve(spec).metric
    runner = EnvRunner(make_vector_env(spec.env), StepCounter(), metric.info_keys)
    try:
        policy = ControllerPolicy(controller, runner)
        ev = evaluate(policy, runner, metric, spec.train.eval_sets, "eval", seed)
    finally:
        runner.envs.close()
    return ev.score, ev.stderr


def constant_rate_scores(
    rates=(0.2, 0.25), seed: int = 777, spec_file: str = PAPER_SPEC
) -> dict[str, tuple[float, float]]:
    """A spec's metric and evaluation protocol (the paper's by default), applied to constant
    rates."""
    return {
        f"constant rate {rate}": controller_score(spec_file, ConstantRate(rate), seed)
        for rate in rates
    }


AIMD = "AIMD (TCP-like, reads drops and queues)"
DCTCP = "DCTCP-like (RFC 8257: cuts by α/2 of the marked fraction's EWMA)"
# evaluation seeds of the fresh-episode table: the references' 777, `metricwrap eval`'s
# default 12345, and 2, whose traffic congests a constant 0.2
FRESH_SEEDS = (777, 12345, 2)


def scorer(run: Path, reference: object) -> Path | None:
    """make run's spec where ``run`` trained on another form of its metric than ``reference``
    (make run's metric spec; the run is scored on make run's form then), else None (its own)."""
    return None if load_spec(run / "spec.yaml").metric == reference else ROOT / RUN_SPEC


def fresh_episode_table(grouped: dict[str, list]) -> list[str]:
    """Each run's final policy and each reference controller on fresh episodes (5 sets of
    n_η, make run's protocol) at every seed of ``FRESH_SEEDS``: the traffic draws of one
    evaluation seed favour some policies, so the comparison is made at three."""
    from metricwrap.evaluation import evaluate_run

    head = " | ".join(f"seed {seed}" for seed in FRESH_SEEDS)
    lines = [
        "Fresh episodes (`metricwrap eval RUN --seed S`; a method's row: the mean over its "
        "runs, each run's score in brackets; a controller's: its score ± s.e.):",
        "",
        f"| policy | {head} | mean over the seeds |",
        "|---|" + "---:|" * (len(FRESH_SEEDS) + 1),
    ]
    reference = load_spec(ROOT / RUN_SPEC).metric
    for label, runs in grouped.items():
        metric_specs = [scorer(r, reference) for r in runs]
        scores = [
            [evaluate_run(r, 5, seed, m)[1].score for r, m in zip(runs, metric_specs)]
            for seed in FRESH_SEEDS
        ]
        cells = [f"{np.mean(v):.3f} ({', '.join(f'{x:.2f}' for x in v)})" for v in scores]
        lines.append(f"| {label} | {' | '.join(cells)} | {np.mean(scores):.3f} |")
    controllers = {f"constant rate {r}": ConstantRate(r) for r in (0.2, 0.225, 0.25)}
    controllers[AIMD] = AIMDController()
    controllers[DCTCP] = DCTCPController()
    for name, controller in controllers.items():
        scores = [controller_score(RUN_SPEC, controller, seed) for seed in FRESH_SEEDS]
        cells = [f"{v:.3f} ± {se:.3f}" for v, se in scores]
        lines.append(f"| {name} | {' | '.join(cells)} | {np.mean([v for v, _ in scores]):.3f} |")
    return lines


def studies() -> dict[str, list[Method]]:
    return {
        "distributions": [
            Method(f"ppo, {d}", PAPER_SPEC, (*DIST_BASE, f"agent.params.distribution={d}"))
            for d in ("gaussian", "squashed", "beta")
        ],
        "main": [
            Method("lr4gpm", SPEC),
            Method("ppo (Iroko's engineered reward, ω=1)", SPEC, ("train.method=ppo",)),
        ],
        # reward.decompose (issue 14, item 4) and metricwrap's default selection on `make run`
        "decompose": [
            Method("lr4gpm, learned (make run)", MAIN_SPEC),
            Method("lr4gpm, auto: throughput exact", HYBRID_SPEC),
            Method("lr4gpm, learned, default selection", MAIN_SPEC, DEFAULT_SELECTION),
        ],
        # make run's policy (one actor shared by every host on its own view)
        # for each method: the exact gradient (make run), LR4GPM learning r_ψ with
        # metricwrap's default selection, the hybrid reward under a fitted polynomial ρ̂ and
        # under the declared ρ, PPO on Iroko's engineered reward at two ω
        "shared": [
            Method("metricwrap, every component exact (make run)", RUN_SPEC),
            Method("lr4gpm, learned, default selection", RUN_SPEC, LEARNED_DEFAULT),
            Method("lr4gpm, auto: throughput exact, delay learned", RUN_SPEC, HYBRID_METRIC),
            Method(
                "lr4gpm, auto, ρ̂ of the declared ρ (known form, RRD)",
                RUN_SPEC,
                (*HYBRID_METRIC, "reward.aggregator.family=known_form", "reward.fit_loss=rrd"),
            ),
            *(
                Method(
                    f"ppo (Iroko's engineered reward, ω={w})",
                    RUN_SPEC,
                    ("train.method=ppo", f"env.kwargs.omega={w}"),
                )
                for w in (1.0, 0.25)
            ),  # fmt: skip
        ],
        # the paper takes PPO's best over the engineered reward's queue weight ω; ω = 4 (a
        # heavier queue penalty) is the next value to run
        "omega": [
            Method(
                f"ppo (Iroko's engineered reward, ω={w})",
                SPEC,
                ("train.method=ppo", f"env.kwargs.omega={w}"),
            )  # fmt: skip
            for w in (0.25,)
        ],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--study", choices=sorted(studies()), required=True)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=None, help="default: the spec's total_steps")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--last", type=int, default=1, help="mean of the last N evaluations")
    ap.add_argument("--aggregate", action="store_true", help="only tabulate the runs there")
    args = ap.parse_args()
    methods = studies()[args.study]
    steps = args.steps or load_spec(ROOT / methods[0].spec).train.total_steps
    out = ROOT / f"bench/runs/iroko_tuned/{args.study}-{steps // 1000}k"
    seeds = list(range(args.seeds))
    unfinished: list[str] = []
    if args.aggregate:  # tabulate the finished runs there; list the unfinished ones apart
        grouped = {}
        for m in methods:
            runs = [out / m.label / f"seed{s}" for s in seeds]
            grouped[m.label] = [r for r in runs if finished(r)]
            unfinished += [
                f"- unfinished, not in the table: `{m.label}` {r.name}, last evaluation "
                f"{final_metrics(r):.4f}, {env_steps(r):,} env steps done"
                for r in runs
                if (r / "metrics.csv").exists() and not finished(r)
            ]
    else:
        grouped = run_matrix(methods, seeds, steps, out, args.workers)
    refs = constant_rate_scores()
    if args.study == "shared":  # make run's own metric and protocol, and a closed-loop reference
        refs = constant_rate_scores(spec_file=RUN_SPEC)
        refs[AIMD] = controller_score(RUN_SPEC, AIMDController(), 777)
        refs[DCTCP] = controller_score(RUN_SPEC, DCTCPController(), 777)
    plot = ROOT / f"bench/results/iroko_tuned_{args.study}.png"
    plot_grouped(
        grouped,
        plot,
        f"Iroko fat-tree ({args.study}): log(throughput) − log(delay)",
        {k: v for k, (v, _) in refs.items()},
    )
    command = f".venv/bin/python -m bench.iroko_tuned --study {args.study} --seeds {args.seeds}"
    command += f" --steps {steps}" if args.steps else ""
    command += f" --last {args.last}" if args.last != 1 else ""
    command += " --aggregate" if args.aggregate else ""
    lines = header(f"Iroko fat-tree, tuned settings: the {args.study} study", command)
    lines += [
        f"Runs: `{out.relative_to(ROOT)}`. Metric log(Mbit/s) − log(ms), evaluated as the mean "
        "over 5 sets of n_η = 10 fresh episodes; every env step the method used is counted. "
        + (
            "Final = the last evaluation."
            if args.last == 1
            else f"Final = the mean of each run's last {args.last} evaluations."
        ),
        "",
        *(
            f"- `{m.label}`: `{m.spec}` with "
            + (", ".join(f"`{s}`" for s in m.sets) or "no overrides")
            for m in methods
        ),
        "",
    ]
    lines += table(grouped, args.last)
    lines += ["", *unfinished] if unfinished else []
    kind = "reference controller" if args.study == "shared" else "state-independent policy"
    lines += ["", f"| {kind} (same protocol) | metric (± s.e.) |", "|---|---:|"]
    lines += [f"| {k} | {v:.4f} ± {se:.4f} |" for k, (v, se) in refs.items()]
    if args.study == "shared":
        lines += ["", *fresh_episode_table(grouped)]
    lines += ["", f"![curves]({plot.name})", ""]
    (ROOT / f"bench/results/iroko_tuned_{args.study}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
