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
"""

from __future__ import annotations

import argparse

from bench.compare import ROOT, Method, header, mean_se, plot_grouped, run_matrix, table
from bench.iroko_tuned import constant_rate_scores
from bench.tune_report import study_table
from metricwrap.evaluation import evaluate_run
from metricwrap.loader import load_spec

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
STUDY_COMMIT = "e44362e"  # what the committed studies ran (2026-12-18, 14:18–16:40 UTC)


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


def confirm(seeds: list[int], workers: int) -> None:
    methods = []
    for study, (_, title) in STUDIES.items():
        best = TUNE / study / "best.yaml"
        if not best.exists():
            raise SystemExit(
                f"{best.relative_to(ROOT)} is missing: run the study's `metricwrap tune` command "
                "again (it completes a stopped study and writes best.yaml)"
            )
        methods.append(Method(f"{title}, tuned", str(best.relative_to(ROOT))))
    steps = load_spec(ROOT / methods[0].spec).train.total_steps
    out = TUNE / "confirm"
    grouped = run_matrix(methods, seeds, steps, out, workers)
    refs = constant_rate_scores(spec_file=EXACT)
    catalog = constant_rate_scores(spec_file=CATALOG_FORM)
    plot = ROOT / "bench/results/iroko_tune_confirm.png"
    plot_grouped(
        grouped,
        plot,
        "Iroko fat-tree, each study's best on fresh seeds",
        {k: v for k, (v, _) in refs.items()},
    )
    command = ".venv/bin/python -m bench.iroko_tune --confirm --seeds " + ",".join(map(str, seeds))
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
    lines += [
        "",
        "The final policies on the catalog's form of the metric (`specs/iroko_hybrid.yaml`: the "
        "delay a per-episode mean, averaged over the set; `metricwrap eval RUN --metric "
        "specs/iroko_hybrid.yaml`, 5 sets of 10 fresh episodes):",
        "",
        "| method | catalog metric (mean ± s.e. over seeds) | per seed |",
        "|---|---:|---|",
    ]
    for label, runs in grouped.items():
        v = [evaluate_run(r, metric_spec=ROOT / CATALOG_FORM)[1].score for r in runs]
        mean, se = mean_se(v)
        lines.append(f"| {label} | {mean:.4f} ± {se:.4f} | {', '.join(f'{x:.3f}' for x in v)} |")
    lines += [
        "",
        "| state-independent policy (same protocol) | exact metric | catalog metric |",
        "|---|---:|---:|",
    ]
    lines += [
        f"| {k} | {v:.4f} ± {se:.4f} | {catalog[k][0]:.4f} ± {catalog[k][1]:.4f} |"
        for k, (v, se) in refs.items()
    ]
    lines += ["", f"![curves]({plot.name})", ""]
    (ROOT / "bench/results/iroko_tune_confirm.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--report", action="store_true", help="tabulate the studies")
    ap.add_argument("--confirm", action="store_true", help="run each best on fresh seeds")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    if args.report:
        report()
    if args.confirm:
        confirm([int(s) for s in args.seeds.split(",")], args.workers)


if __name__ == "__main__":
    main()
