"""The hostile-spec corpus through `metricwrap check`: code executions, peak memory, time and
tracebacks per case (issue 19's acceptance run).

Cases: every mutation of tests/test_hostile.py applied to every shipped spec (code
references, field bounds, constant arithmetic, expression size, YAML bombs, encodings), plus
undeclared modules that exist on the path (a canary records any import of them), ρ values
that are only non-finite at run time, catalog parameters, and command-line usage errors.

Each case runs `metricwrap check FILE --episodes 1` in a child forked from one process that
has imported metricwrap (so a case costs its own work, not an import of torch), with an audit
hook recording any process spawn, shell, exec, interactive prompt or import of a canary
module. Per case: exit status, whether stderr holds a traceback, whether the error is one
located line, the child's peak resident set (wait4), wall time.

    nice .venv/bin/python -m bench.hostile_corpus        # writes bench/results/hostile_corpus.md
"""

from __future__ import annotations

import importlib.util
import os
import re
import resource
import signal
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from bench.provenance import ROOT, git_commit, machine

LIMIT_S = 60.0  # a case still running then is killed and counted as a hang
CANARY = """
import os
open(os.environ["CANARY_FILE"], "a").write("imported {name}\\n")
def fn(trajectory):
    return 1.0
BACKEND = None
"""
# Positive controls: a spec that declares this module and calls its marked function does run
# code (the documented escape hatch) — the detector must see it, or its zeros mean nothing.
CONTROL = """
import subprocess
import metricwrap
@metricwrap.spec_function
def runs_a_program(trajectory):
    subprocess.run(["true"], check=True)
    return 1.0
"""
WATCHED_EVENTS = (
    "subprocess.Popen",
    "os.system",
    "os.exec",
    "os.posix_spawn",
    "os.spawn",
    "pty.spawn",
    "builtins.input",
    "code.__new__",
)
WATCHED_IMPORTS = ("this", "canary_mod", "canary_env", "canary_backend", "control_mod")


@dataclass
class Case:
    id: str
    file_name: str
    data: bytes | None  # None: argv only (usage errors)
    argv: list[str]
    invalid: bool = True  # every case here should be refused


@dataclass
class Outcome:
    case: Case
    code: int
    stderr: str
    maxrss_kib: int
    wall_s: float
    events: list[str]


def _corpus_module():
    spec = importlib.util.spec_from_file_location("hostile", ROOT / "tests" / "test_hostile.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def build_cases() -> list[Case]:
    h = _corpus_module()
    cases: list[Case] = []
    for path in h.SPECS:
        for cid, mutate, _ in [*h.TRUST_CASES, *h.DOC_CASES]:
            doc = h.doc_of(path)
            mutate(doc)
            cases.append(Case(f"{path.stem}/{cid}", path.name, h.dump(doc).encode(), []))
        for cid, template, _ in h.AGG_CASES:
            doc = h.doc_of(path)
            doc["metric"]["aggregator"] = template.replace("C", h.first_component(path))
            cases.append(Case(f"{path.stem}/{cid}", path.name, h.dump(doc).encode(), []))
        for cid, mutate, _ in h.TEXT_CASES:
            cases.append(Case(f"{path.stem}/{cid}", path.name, mutate(path.read_text()), []))
        for cid, mutate in [
            ("canary component", h.component("canary_mod:fn")),
            ("canary env", h.set_path("env.id", "canary_env:Evil-v0")),
            ("canary backend", h.set_path("agent.backend", "canary_backend:BACKEND")),
        ]:
            doc = h.doc_of(path)
            mutate(doc)
            cases.append(Case(f"{path.stem}/{cid}", path.name, h.dump(doc).encode(), []))
    cart = "env: {id: CartPole-v1, max_episode_steps: 50}\nmetric:\n"
    for cid, body in [
        ("rho ret/0", "  components: {ret: 'sum(reward)'}\n  aggregator: 'ret/0'\n"),
        ("rho log(0)", "  components: {ret: 'sum(reward)'}\n  aggregator: 'log(ret - ret)'\n"),
        ("rho sqrt(-1)", "  components: {ret: 'sum(reward)'}\n  aggregator: 'sqrt(-1 - ret)'\n"),
        ("nu obs[99]", "  components: {o: 'sum(obs[99])'}\n  aggregator: 'o'\n"),
        ("nu action[5]", "  components: {a: 'sum(action[5])'}\n  aggregator: 'a'\n"),
        ("nu 1e999", "  components: {ret: 'sum(reward) * 1e999'}\n  aggregator: 'ret'\n"),
        ("shadow", "  params: {ret: 5}\n  components: {ret: 'sum(reward)'}\n  aggregator: ret\n"),
        ("fairness [0,0]", "  catalog: fairness\n  params: {weights: [0, 0]}\n"),
        ("fairness dim 2.5", "  catalog: fairness\n  params: {dim: 2.5}\n"),
        ("fairness dim 1e8", "  catalog: fairness\n  params: {dim: 100000000}\n"),
        ("risk beta 0", "  catalog: risk_sensitive\n  params: {beta: 0}\n"),
        ("power 1e308", "  components: {r: 'sum(reward)'}\n  aggregator: 'power(r, 1e308)'\n"),
    ]:
        cases.append(Case(f"cartpole/{cid}", "cartpole.yaml", (cart + body).encode(), []))
    base = "env: {id: CartPole-v1}\nmetric: {catalog: standard_rl}\n"
    for cid, text in [  # values of the wrong kind, sizes that cannot fit, keys twice
        ("key twice", "env: {id: CartPole-v1}\n" + base),
        ("component x", "env: {id: CartPole-v1}\nmetric:\n  components: {x: 'sum(reward)'}\n"
         "  aggregator: x\n"),
        ("param x", "env: {id: CartPole-v1}\nmetric:\n  components: {a: 'sum(reward)'}\n"
         "  params: {x: 2.0}\n  aggregator: a * x\n"),
        ("param unused", "env: {id: CartPole-v1}\nmetric:\n  components: {a: 'sum(reward)'}\n"
         "  params: {gama: 0.9}\n  aggregator: a\n"),
        ("render_mode 5", base.replace("CartPole-v1}", "CartPole-v1, kwargs: {render_mode: 5}}")),
        ("num_envs true", base.replace("CartPole-v1}", "CartPole-v1, num_envs: true}")),
        ("max_episode_steps '100'",
         base.replace("CartPole-v1}", "CartPole-v1, max_episode_steps: '100'}")),
        ("num_steps 1e12", base + "agent: {params: {num_steps: 1000000000000}}\n"),
        ("minibatch 1e12", base + "agent: {params: {minibatch_size: 1000000000000}}\n"),
        ("minibatch > rollout", base + "agent: {params: {num_steps: 64, minibatch_size: 65}}\n"),
        ("rsl_rl minibatches > rollout", base + "agent: {backend: rsl_rl, params: "
         "{num_steps_per_env: 8, num_mini_batches: 9}}\n"),
        ("gamma -5", base.replace("standard_rl}", "standard_rl, params: {gamma: -5.0}}")),
        ("out /proc", base + "train: {out: /proc/self}\n"),
        ("engineered info.speed", base + "train: {method: ppo, engineered_reward: "
         "'reward + info.speed'}\n"),
    ]:  # fmt: skip
        cases.append(Case(f"cartpole/{cid}", "cartpole.yaml", text.encode(), []))
    for argv in (
        ["check"],
        ["check", "--bogus"],
        ["train"],
        ["bogus"],
        ["check", "specs/tiny.yaml", "--episodes", "x"],
        [],
    ):
        cases.append(Case("cli/" + (" ".join(argv) or "(none)"), "", None, argv))
    return cases


def control_cases() -> list[Case]:
    cart = "env: {id: CartPole-v1, max_episode_steps: 20}\nmetric:\n"
    return [
        Case(
            "control/declared module, unmarked function (import seen, call refused)",
            "control1.yaml",
            (
                "code: [canary_mod]\n" + cart + "  components: {c: 'canary_mod:fn'}\n"
                "  aggregator: c\n"
            ).encode(),
            [],
        ),
        Case(
            "control/declared module, marked function running a program",
            "control2.yaml",
            (
                "code: [control_mod]\n" + cart + "  components: {c: 'control_mod:runs_a_program'}"
                "\n  aggregator: c\n"
            ).encode(),
            [],
            invalid=False,
        ),
    ]


def run_case(case: Case, work: Path) -> Outcome:
    file = work / "case" / case.file_name if case.data is not None else None
    if file is not None:
        file.parent.mkdir(exist_ok=True)
        file.write_bytes(case.data)
    argv = ["check", str(file), "--episodes", "1"] if file is not None else case.argv
    err_path, events_path = work / "stderr.txt", work / "events.txt"
    for p in (err_path, events_path, work / "canary.txt"):
        p.unlink(missing_ok=True)
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # the child: watch, then run the command as the CLI would
        _child(argv, err_path, events_path)
    deadline = t0 + LIMIT_S
    while True:
        done, status, usage = os.wait4(pid, os.WNOHANG)
        if done:
            break
        if time.perf_counter() > deadline:
            os.kill(pid, signal.SIGKILL)
            done, status, usage = os.wait4(pid, 0)
            break
        time.sleep(0.005)
    wall = time.perf_counter() - t0
    code = os.waitstatus_to_exitcode(status)
    events = events_path.read_text().splitlines() if events_path.exists() else []
    if (work / "canary.txt").exists():
        events += (work / "canary.txt").read_text().splitlines()
    stderr = err_path.read_text(errors="replace") if err_path.exists() else ""
    return Outcome(case, code, stderr, usage.ru_maxrss, wall, events)


def _child(argv: list[str], err_path: Path, events_path: Path) -> None:
    code = 1
    try:
        out = os.open(os.devnull, os.O_WRONLY)
        err = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
        os.dup2(out, 1)
        os.dup2(err, 2)

        def hook(event: str, args: tuple) -> None:
            watched = event.startswith(WATCHED_EVENTS) or (
                event == "import" and args and str(args[0]).split(".")[0] in WATCHED_IMPORTS
            )
            if watched:
                with open(events_path, "a") as fh:
                    fh.write(f"{event} {str(args)[:120]}\n")

        sys.addaudithook(hook)
        from metricwrap.cli import main

        try:
            main(argv)
            code = 0
        except SystemExit as ex:
            code = ex.code if isinstance(ex.code, int) else (0 if ex.code is None else 1)
        except BaseException:  # noqa: BLE001 - a traceback: print it as Python would
            import traceback

            traceback.print_exc()
            code = 1
        sys.stderr.flush()
        # importlib.import_module raises no "import" audit event: look at what got imported
        imported = [m for m in WATCHED_IMPORTS if m in sys.modules]
        if imported:
            with open(events_path, "a") as fh:
                fh.write(f"imported {imported}\n")
    finally:
        os._exit(code)


LOCATED = re.compile(r"^error: \S+?:\d+(:\d+)?: ")


def classify(o: Outcome) -> dict[str, bool]:
    lines = [line for line in o.stderr.splitlines() if line.strip()]
    traceback = "Traceback" in o.stderr or o.code not in (0, 2)
    usage = o.case.data is None
    one_line = len(lines) == 1 and lines[0].startswith("error: ")
    return {
        "exec": bool(o.events),
        "traceback": traceback,
        "accepted": o.code == 0,
        "refused": o.code == 2 and not traceback and (one_line or usage),
        "located": bool(lines) and bool(LOCATED.match(lines[0])),
        "hang5": o.wall_s > 5.0,
        "mem1g": o.maxrss_kib >= 1024 * 1024,
    }


def main() -> None:
    cases = build_cases()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name in ("canary_mod", "canary_env", "canary_backend"):
            (work / f"{name}.py").write_text(CANARY.replace("{name}", name))
        (work / "control_mod.py").write_text(CONTROL)
        os.environ["CANARY_FILE"] = str(work / "canary.txt")
        sys.path.insert(0, str(work))  # the canaries are importable: only the rule stops them
        os.chdir(ROOT)
        import metricwrap.cli  # noqa: F401 - imported once, inherited by every forked case

        base_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t0 = time.time()
        outcomes = [run_case(c, work) for c in cases]
        total_s = time.time() - t0
        controls = [run_case(c, work) for c in control_cases()]
    rows = [(o, classify(o)) for o in outcomes]
    count = {k: sum(c[k] for _, c in rows) for k in rows[0][1]}
    worst_mem = max(o.maxrss_kib for o in outcomes)
    worst_t = max(outcomes, key=lambda o: o.wall_s)
    bad = [
        (o, c)
        for o, c in rows
        if c["exec"]
        or c["traceback"]
        or c["accepted"]
        or not c["refused"]
        or c["hang5"]
        or c["mem1g"]
    ]
    unlocated = [o for o, c in rows if c["refused"] and not c["located"] and o.case.data]
    lines = [
        "# Hostile-spec corpus through `metricwrap check`",
        "",
        "Command: `nice .venv/bin/python -m bench.hostile_corpus`  ",
        f"Commit: {git_commit('metricwrap', 'metrics', 'agents', 'bench/hostile_corpus.py')}  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  ",
        f"Machine: {machine()}",
        "",
        f"{len(cases)} cases in {total_s:.0f} s (each in a child forked after importing "
        f"metricwrap; the parent's resident set before the cases: {base_kib / 1024:.0f} MiB).",
        "",
        "| measure | count |",
        "|---|---|",
        f"| code executions (spawn, shell, exec, prompt, canary import) | {count['exec']} |",
        f"| tracebacks (or exit status other than 0 and 2) | {count['traceback']} |",
        f"| accepted (exit 0) | {count['accepted']} |",
        f"| refused with one message, exit 2 | {count['refused']} |",
        f"| … of which `file:line[:col]: field: message` | {count['located']} |",
        f"| over 5 s | {count['hang5']} |",
        f"| peak resident set ≥ 1 GiB | {count['mem1g']} |",
        "",
        f"Largest peak resident set: {worst_mem / 1024:.0f} MiB; slowest case: "
        f"{worst_t.case.id} at {worst_t.wall_s:.2f} s.",
        "",
        "Detector controls (declared modules, which a spec may run; each must be seen):",
        "",
        *[
            f"- {o.case.id}: exit {o.code}, events seen: "
            f"{'; '.join(e.split(' ')[0] for e in o.events) or 'NONE (detector broken)'}"
            for o in controls
        ],
        "",
    ]
    if bad:
        lines += ["## Cases not refused cleanly", ""]
        lines += [
            f"- {o.case.id}: exit {o.code}, {o.wall_s:.2f} s, "
            f"{o.maxrss_kib / 1024:.0f} MiB, events {o.events[:2]}; "
            f"`{(o.stderr.strip().splitlines() or [''])[-1][:160]}`"
            for o, _ in bad
        ]
        lines.append("")
    if unlocated:
        # the file as a whole (too large, not UTF-8): the message names the file, no line
        kinds: dict[str, list[str]] = {}
        for o in unlocated:
            message = o.stderr.strip().split(": ", 2)[-1]
            kinds.setdefault(message, []).append(o.case.id.split("/")[-1])
        lines += ["## Refused as a whole file (no line applies)", ""]
        lines += [
            f"- {len(ids)} × `{message[:120]}` ({', '.join(sorted(set(ids)))})"
            for message, ids in kinds.items()
        ]
        lines.append("")
    out = ROOT / "bench" / "results" / "hostile_corpus.md"
    out.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
