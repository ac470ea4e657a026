"""Issue 14's fair search on Iroko (fat-tree): `metricwrap tune` with the same trials, steps and
policy knobs for metricwrap (``specs/iroko_exact.yaml``: PPO on the chain rule's gradient of
the declared metric, every component exact) and for PPO on Iroko's engineered reward (the same
spec with ``train.method=ppo``; ω searched too), then each study's best configuration on
fresh seeds — the tuned seed is not among them, so the confirmation is not the search's own
luck.

The studies (run them first; each is resumable):

    metricwrap tune specs/iroko_exact.yaml --space specs/spaces/iroko_space.yaml --trials 8 \\
      --max-concurrent 2 --set train.total_steps=200000 --set train.eval_every=25000 \\
      --out bench/runs/iroko_tune/metricwrap
    metricwrap tune specs/iroko_exact.yaml --space specs/spaces/iroko_engineered_space.yaml \\
      --trials 8 --max-concurrent 2 --set train.method=ppo --set train.total_steps=200000 \\
      --set train.eval_every=25000 --out bench/runs/iroko_tune/ppo_engineered

then:

    .venv/bin/python -m bench.iroko_tune --report            # the studies' tables
    .venv/bin/python -m bench.iroko_tune --confirm --seeds 1,2,3

Results: ``bench/results/iroko_tune.md`` (report) and ``bench/results/iroko_tune_confirm.md``.

Those studies predate make run's policy (one actor shared by every host). ``--shared`` runs the
search again on ``specs/iroko_shared.yaml`` (make run's spec before per-host credit), where the
target is: LR4GPM with the hybrid reward (throughput exact, r_ψ learns the delay, ρ̂ of the
declared ρ — the LR4GPM arm whose seeds agreed best) against PPO on the engineered reward (ω
searched too), over one set of policy knobs (``specs/spaces/iroko_shared_space.yaml``, and
``iroko_shared_engineered_space.yaml`` with ω), side by side on the cores, trial 0 of each the
spec's own values:

    .venv/bin/python -m bench.iroko_tune --shared --trials 6        # the studies, then the report
    .venv/bin/python -m bench.iroko_tune --shared --report
    .venv/bin/python -m bench.iroko_tune --shared --confirm --seeds 1,2,3

Studies under ``bench/runs/iroko_tune/shared-200k/``; results
``bench/results/iroko_tune_shared.md`` and ``bench/results/iroko_tune_shared_confirm.md``.
"""

from __future__ import annotations

import argparse

from bench.compare import ROOT, Method, header, mean_se, plot_grouped, run_matrix, table
from bench.iroko_tuned import HYBRID_METRIC, RUN_SPEC, constant_rate_scores
from bench.tune_report import FIXED, add_spec_trial, run_side_by_side, study_table, tune_command
from metricwrap.envs.iroko.env import IrokoConfig
from metricwrap.evaluation import evaluate_run
from metricwrap.loader import load_spec, parse_override
from metricwrap.sweep.space import load_space, spec_point

EXACT = "specs/iroko_exact.yaml"  # the studies' spec and metric
CATALOG_FORM = "specs/iroko_hybrid.yaml"  # make run's metric on the same env

STUDIES = {
    "metricwrap": ("specs/spaces/iroko_space.yaml", "metricwrap, exact metric (iroko_exact)"),
    "ppo_engineered": (
        "specs/spaces/iroko_engineered_space.yaml",
        "PPO, Iroko's engineered reward",
    ),
}
TUNE = ROOT / "bench/runs/iroko_tune"
STUDY_COMMIT = "e44362e"  # the commit the trials of bench/results/iroko_tune.md ran at


# make run's spec (the shared actor), LR4GPM's hybrid: iroko_tuned's best LR4GPM arm
HYBRID_KNOWN_FORM = (*HYBRID_METRIC, "reward.aggregator.family=known_form", "reward.fit_loss=rrd")
SHARED_STEPS = 200_000  # make run's budget, the horizon of its schedules
SHARED_BUDGET = (f"train.total_steps={SHARED_STEPS}", "train.eval_every=25000")
SHARED = {
    "lr4gpm": (
        "specs/spaces/iroko_shared_space.yaml",
        "LR4GPM, throughput exact, delay learned (known form, RRD)",
        HYBRID_KNOWN_FORM,
    ),
    "ppo_engineered": (
        "specs/spaces/iroko_shared_engineered_space.yaml",
        "PPO, Iroko's engineered reward",
        ("train.method=ppo",),
    ),
}
SHARED_TUNE = TUNE / "shared-200k"
# the env's own values of the kwargs a space searches and the spec leaves out (ω)
ENV_DEFAULTS = {f"env.kwargs.{k}": f.default for k, f in IrokoConfig.model_fields.items()}


def shared_start(study: str) -> dict:
    """Trial 0 of a shared study: the spec's own values, the env's defaults where it has none.

    >>> shared_start("ppo_engineered")["env.kwargs.omega"]
    1.0
    >>> shared_start("lr4gpm")["agent.params.learning_rate"]
    0.0003
    """
    space_file, _, sets = SHARED[study]
    space = load_space(ROOT / space_file)
    fixed = dict(parse_override(s) for s in sets)
    missing = {p: v for p, v in ENV_DEFAULTS.items() if p in space.params}
    text = (ROOT / RUN_SPEC).read_text()
    point, why = spec_point(space, text, RUN_SPEC, {**fixed, **missing})
    if point is None:
        raise SystemExit(f"{RUN_SPEC} lies outside {space_file}: {why}")
    return point


def shared_search(trials: int, cpus: int) -> None:
    each = max(1, cpus // len(SHARED))
    commands = {}
    for study, (space, _, sets) in SHARED.items():
        out = SHARED_TUNE / study
        add_spec_trial(out, shared_start(study))
        commands[out] = tune_command(RUN_SPEC, space, trials, each, out, (*sets, *SHARED_BUDGET))
    run_side_by_side(commands)


def shared_report() -> None:
    lines = header(
        "Iroko fat-tree on make run's policy: the fair search (metricwrap tune) — "
        "LR4GPM's hybrid vs PPO-engineered",
        ".venv/bin/python -m bench.iroko_tune --shared --report",
    )
    lines += [
        f"Both studies on `{RUN_SPEC}` (one actor shared by every host), {SHARED_STEPS:,} env "
        "steps a trial (every step counted), one seed (0), objective the mean of the last 3 "
        "evaluations (every 25k, 5 sets of 10 fresh episodes). LR4GPM's fixed overrides: "
        + ", ".join(f"`{s}`" for s in HYBRID_KNOWN_FORM)
        + ".",
        "",
    ]
    for study, (space, title, sets) in SHARED.items():
        fixed = (*FIXED, *(parse_override(s)[0] for s in sets))
        lines += study_table(
            SHARED_TUNE / study, space, title, fixed=fixed, start=shared_start(study)
        )
    out = ROOT / "bench/results/iroko_tune_shared.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def report() -> None:
    lines = header(
        "Iroko fat-tree: the fair search (metricwrap tune) — metricwrap vs PPO-engineered",
        ".venv/bin/python -m bench.iroko_tune --report",
    )
    lines += [
        f"The trials ran from a checkout at {STUDY_COMMIT}: the training code of this report's "
        "commit less the `agent.params` fields added after it (all off by default), beside "
        "other training runs on the same 2 cores. Each evaluation: 5 sets of 10 fresh episodes.",
        "",
    ]
    for study, (space, title) in STUDIES.items():
        lines += study_table(TUNE / study, space, title)
    out = ROOT / "bench/results/iroko_tune.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def confirm(seeds: list[int], workers: int, shared: bool = False) -> None:
    """Each study's best on fresh seeds (the shared studies' with ``shared``)."""
    base, spec, name = (SHARED_TUNE, RUN_SPEC, "_shared") if shared else (TUNE, EXACT, "")
    titles = (
        {k: v[1] for k, v in SHARED.items()} if shared else {k: v[1] for k, v in STUDIES.items()}
    )
    methods = []
    for study, title in titles.items():
        best = base / study / "best.yaml"
        if not best.exists():
            raise SystemExit(
                f"{best.relative_to(ROOT)} is missing: run the study's `metricwrap tune` command "
                "again (it completes a stopped study and writes best.yaml)"
            )
        methods.append(Method(f"{title}, tuned", str(best.relative_to(ROOT))))
    steps = load_spec(ROOT / methods[0].spec).train.total_steps
    out = base / "confirm"
    grouped = run_matrix(methods, seeds, steps, out, workers)
    refs = constant_rate_scores(spec_file=spec)
    plot = ROOT / f"bench/results/iroko_tune{name}_confirm.png"
    plot_grouped(
        grouped,
        plot,
        "Iroko fat-tree, each study's best on fresh seeds",
        {k: v for k, (v, _) in refs.items()},
    )
    command = ".venv/bin/python -m bench.iroko_tune " + ("--shared " if shared else "")
    command += "--confirm --seeds " + ",".join(map(str, seeds))
    lines = header("Iroko fat-tree: each study's best configuration on fresh seeds", command)
    lines += [
        f"Runs: `{out.relative_to(ROOT)}`; seeds {seeds} (the studies tuned on seed 0). Every "
        "env step counted; final = the mean of each run's last 3 evaluations (the studies' "
        "objective).",
        "",
        *(f"- `{m.label}`: `{m.spec}`" for m in methods),
        "",
    ]
    lines += table(grouped, last=3)
    # every row's final policy on one form of the metric: the shared LR4GPM trains and is
    # evaluated above on the catalog's form, PPO on make run's; the old studies on the exact one
    score_spec = RUN_SPEC if shared else CATALOG_FORM
    what = (
        "make run's form of the metric (`specs/iroko.yaml`; the LR4GPM rows above are on their "
        "own, the catalog's, form: the delay a per-episode mean, averaged over the set)"
        if shared
        else "the catalog's form of the metric (`specs/iroko_hybrid.yaml`: the delay a "
        "per-episode mean, averaged over the set)"
    )
    lines += [
        "",
        f"The final policies on {what}; `metricwrap eval RUN --metric {score_spec}`, 5 sets of "
        "10 fresh episodes:",
        "",
        "| method | metric (mean ± s.e. over seeds) | per seed |",
        "|---|---:|---|",
    ]
    scoring = load_spec(ROOT / score_spec).metric

    def score(run) -> float:  # its own metric where that is the one (ω is not the env's)
        own = load_spec(run / "spec.yaml").metric == scoring
        return evaluate_run(run, metric_spec=None if own else ROOT / score_spec)[1].score

    for label, runs in grouped.items():
        v = [score(r) for r in runs]
        mean, se = mean_se(v)
        lines.append(f"| {label} | {mean:.4f} ± {se:.4f} | {', '.join(f'{x:.3f}' for x in v)} |")
    forms = {spec: refs}
    if not shared:
        forms[CATALOG_FORM] = constant_rate_scores(spec_file=CATALOG_FORM)
    lines += [
        "",
        "| state-independent policy (same protocol) | "
        + " | ".join(f"`{f}`" for f in forms)
        + " |",
        "|---|" + "---:|" * len(forms),
    ]
    lines += [
        f"| {k} | " + " | ".join(f"{f[k][0]:.4f} ± {f[k][1]:.4f}" for f in forms.values()) + " |"
        for k in refs
    ]
    lines += ["", f"![curves]({plot.name})", ""]
    (ROOT / f"bench/results/iroko_tune{name}_confirm.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", action="store_true", help="the studies on make run's policy")
    ap.add_argument("--trials", type=int, default=None, help="run the shared studies to N trials")
    ap.add_argument("--report", action="store_true", help="tabulate the studies")
    ap.add_argument("--confirm", action="store_true", help="run each best on fresh seeds")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--workers", type=int, default=2, help="cores for the runs")
    args = ap.parse_args()
    if args.trials is not None and not args.shared:
        ap.error("--trials runs the shared studies: add --shared")
    if args.shared and args.trials is not None:
        shared_search(args.trials, args.workers)
    if args.report or (args.shared and args.trials is not None):
        shared_report() if args.shared else report()
    if args.confirm:
        confirm([int(s) for s in args.seeds.split(",")], args.workers, args.shared)


if __name__ == "__main__":
    main()
