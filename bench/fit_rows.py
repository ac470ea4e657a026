"""``reward.fit_rows: 64`` at 1M env steps: metricwrap's default LR4GPM on Hopper-v5 and
HalfCheetah-v5 with its fit back-propagating through 64 sampled steps of each longer trajectory
(the loss valued on every step), 3 seeds, against the default, which reads every step (the
figures of ``bench/results/sample_efficiency_1M.md``).

    .venv/bin/python -m bench.fit_rows --run        # the two sweeps (resumable), then the page
    .venv/bin/python -m bench.fit_rows              # the page from the runs there

The runs are the mujoco suite's default arm with ``reward.fit_rows=64`` under
``bench/runs/reproduce/<env>-lr4gpm-fit-rows-1M`` (not committed). The page gives, per env,
the metric at 1M (each seed's last 3 evaluations at or before it, mean ± s.e. over seeds, as
the sample-efficiency page reads it) beside the committed
every-row figure and PPO's, the difference in units of its standard error, the wall time and
the reward fit's share of it, and the mean curves of the three arms (the committed ones from
``bench/results/reproduce/mujoco-<env>-1M.curves.csv``). Where a seed-0 run with every row read
is on this machine (``bench/runs/wall_time/<env>-1000000/lr4gpm``, made by
``bench.wall_time --steps 1000000``), it is shown beside it.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

from bench.compare import ROOT, header, mean_se
from bench.sample_efficiency import curve, rows
from bench.wall_time import phases

RUNS = ROOT / "bench/runs/reproduce"
CURVES = ROOT / "bench/results/reproduce"
OUT = ROOT / "bench/results/fit_rows_1M.md"
AT = 1_000_000
#: the committed figures at 1M (bench/results/sample_efficiency_1M.md, commit a7b2e74,
#: 2026-12-22): metric at 1M (last 3), mean ± s.e. over 3 seeds, with every step of each
#: trajectory read (the default then, reward.fit_rows null)
BEFORE = {
    "hopper": {"every row": (253.255, 6.599), "ppo": (246.502, 11.019)},
    "halfcheetah": {"every row": (1386.895, 283.706), "ppo": (1462.699, 426.134)},
}


def at_budget(run: Path) -> float:
    """Mean of the last 3 evaluations at or before ``AT`` env steps (the sample-efficiency
    page's reading)."""
    return float(np.mean([m for _, m in curve(run, AT)[-3:]]))


def seed_line(name: str, run: Path) -> str:
    p = phases(run)
    fit = p["sums"]["reward_fit"]
    return (
        f"| {name} | {p['steps']:,} | {at_budget(run):.1f} | {p['wall']:.0f} | "
        f"{p['wall_no_eval']:.0f} | {fit:.0f} ({fit / p['wall_no_eval']:.0%}) |"
    )


def committed_curves(env: str) -> dict[str, list[tuple[int, float]]]:
    path = CURVES / f"mujoco-{env}-1M.curves.csv"
    out: dict[str, list[tuple[int, float]]] = {}
    names = {
        f"reproduce/{env}-lr4gpm-default-1M/base": "every row (committed)",
        f"reproduce/{env}-ppo-1M/base": "PPO (committed)",
    }
    with open(path) as fh:
        for r in csv.DictReader(fh):
            if r["arm"] in names:
                out.setdefault(names[r["arm"]], []).append(
                    (int(r["env_steps"]), float(r["metric_mean"]))
                )
    return out


def mean_curve(tables: list[list[dict]]) -> list[tuple[int, float]]:
    """Mean over seeds at each evaluation index (seeds' step counts differ by a few hundred)."""
    scored = [[(int(r["env_steps"]), float(r["metric"])) for r in t if r["metric"]] for t in tables]
    n = min(len(s) for s in scored)
    return [
        (int(np.mean([s[i][0] for s in scored])), float(np.mean([s[i][1] for s in scored])))
        for i in range(n)
    ]


def near(curve: list[tuple[int, float]], steps: int) -> float:
    return min(curve, key=lambda p: abs(p[0] - steps))[1]


def section(env: str) -> tuple[list[str], dict]:
    seeds = sorted((RUNS / f"{env}-lr4gpm-fit-rows-1M/base").glob("seed*/outcome.json"))
    runs = [p.parent for p in seeds]
    tables = [rows(r) for r in runs]
    lines = [f"## {env}", ""]
    if not tables:
        return lines + ["Not run.", ""], {}
    new = mean_se([at_budget(r) for r in runs])
    old, ppo = BEFORE[env]["every row"], BEFORE[env]["ppo"]
    se = math.hypot(new[1], old[1])
    lines += [
        f"| arm | seeds | metric at {AT:,} (last 3) | − every row | in s.e. of the difference |",
        "|---|---:|---:|---:|---:|",
        f"| `fit_rows: 64` | {len(tables)} | {new[0]:.1f} ± "
        f"{new[1]:.1f} | {new[0] - old[0]:+.1f} | {(new[0] - old[0]) / se:+.2f} |",
        f"| every row, the default (committed) | 3 | {old[0]:.1f} ± {old[1]:.1f} | | |",
        f"| PPO on the true reward (committed) | 3 | {ppo[0]:.1f} ± {ppo[1]:.1f} | | |",
        "",
        "Per seed (`fit_rows: 64`; wall s with and without periodic evaluation, the reward "
        "fit's seconds and share of the latter):",
        "",
        "| run | env steps | metric at 1M (last 3) | wall s | without evaluation s "
        "| reward fit s |",
        "|---|---:|---:|---:|---:|---:|",
        *(seed_line(r.name, r) for r in runs),
    ]
    paired = ROOT / f"bench/runs/wall_time/{env}-1000000/lr4gpm"
    if (paired / "metrics.csv").exists():
        lines.append(seed_line("seed0, every row (`bench.wall_time`'s 1M pair)", paired))
    curves = {"fit_rows: 64": mean_curve(tables), **committed_curves(env)}
    marks = (250_000, 500_000, 750_000, AT)
    lines += [
        "",
        "Mean curves at a few points (the evaluation nearest each):",
        "",
        "| arm | " + " | ".join(f"{m // 1000}k" for m in marks) + " |",
        "|---|" + "---:|" * len(marks),
        *(
            f"| {name} | " + " | ".join(f"{near(c, m):.1f}" for m in marks) + " |"
            for name, c in curves.items()
        ),
        "",
    ]
    return lines, curves


def plot(curves: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(6 * len(curves), 4))
    for ax, (env, arms) in zip(np.atleast_1d(axes), curves.items()):
        for name, c in arms.items():
            ax.plot([s for s, _ in c], [m for _, m in c], label=name)
        ax.set_title(env)
        ax.set_xlabel("env steps (every step counted)")
        ax.set_ylabel("metric (mean over seeds)")
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", default="hopper,halfcheetah")
    ap.add_argument("--run", action="store_true", help="run (or resume) the sweeps first")
    args = ap.parse_args()
    if args.run:
        from bench.reproduce import Sweep, default_selection_sets, run

        for env in args.envs.split(","):
            sets = (*default_selection_sets(), "reward.fit_rows=64")
            run(Sweep(f"{env}-lr4gpm-fit-rows", f"specs/{env}.yaml", sets), 3, AT, 2)
    lines, curves = [], {}
    for env in args.envs.split(","):
        part, c = section(env)
        lines += part
        if c:
            curves[env] = c
    png = OUT.with_suffix(".png")
    if curves:
        plot(curves, png)
        with open(OUT.with_suffix(".curves.csv"), "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["env", "arm", "env_steps", "metric_mean"])
            for env, arms in curves.items():
                for name, c in arms.items():
                    w.writerows([env, name, s, f"{m:.4f}"] for s, m in c)
    command = ".venv/bin/python -m bench.fit_rows" + (
        f" --envs {args.envs}" if args.envs != "hopper,halfcheetah" else ""
    )
    head = header("`reward.fit_rows: 64` at 1M env steps, against every row", command)
    reading = OUT.read_text().partition("\n## Reading")[2] if OUT.exists() else ""
    kept = ["## Reading" + reading] if reading else []  # the page's own reading, kept
    OUT.write_text("\n".join(head + lines + [f"![curves]({png.name})", ""] + kept))
    print("\n".join(lines))
    print(f"→ {OUT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
