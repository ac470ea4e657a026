"""The hostile corpus: invalid and malicious variants of every shipped spec, each refused with
one located line — no code executed, no memory blow-up, no traceback.

The cases are generated from ``specs/*.yaml`` (every spec × every mutation), so a new spec
is covered by adding it. Each case asserts that loading raises a :class:`SpecError` (any
other exception fails the test: it would be a traceback) whose message is one line, names
the file, and says what the mutation broke.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from ruamel.yaml import YAML

from metricwrap.errors import SpecError
from metricwrap.loader import load_spec, load_spec_text, plain, yaml_rt

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted((ROOT / "specs").glob("*.yaml"))
# the code-execution cases run on every shipped spec; the others (independent of the spec's
# content) on one spec per domain, to keep the suite fast
SAMPLE = [p for p in SPECS if p.stem in ("tiny", "hopper", "iroko", "driving", "reacher_fairness")]
DANGEROUS = [
    "subprocess:run",
    "subprocess:Popen",
    "subprocess:getoutput",
    "pty:spawn",
    "code:interact",
    "builtins:id",
    "builtins:eval",
    "os:system",
    "shutil:rmtree",
    "importlib:import_module",
]


@functools.cache
def _plain_doc(path: Path) -> dict:
    return plain(yaml_rt().load(path.read_text()))


def doc_of(path: Path) -> dict:
    return copy.deepcopy(_plain_doc(path))


def dump(value) -> str:
    """Plain data as one line of YAML flow style (fast; JSON strings are YAML strings)."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)}: {dump(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(dump(v) for v in value) + "]"
    if isinstance(value, float) and not math.isfinite(value):
        return ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf")
    return json.dumps(value)


@functools.cache
def first_component(path: Path) -> str:
    return (
        next(iter(load_spec(path).metric.components))
        if doc_of(path)["metric"].get("components")
        else _catalog_component(path)
    )


def _catalog_component(path: Path) -> str:
    from metricwrap.metrics import Metric

    return Metric(load_spec(path).metric).names[0]


Mutation = Callable[[dict], None]


def set_path(dotted: str, value) -> Mutation:
    def mutate(doc):
        node = doc
        *parents, last = dotted.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value

    return mutate


def component(ref: str) -> Mutation:
    def mutate(doc):
        m = doc["metric"]
        m.pop("catalog", None)
        m["components"] = {"c": ref}
        m["aggregator"] = "c"

    return mutate


# (case id, mutation, substring the message must contain)
TRUST_CASES: list[tuple[str, Mutation, str]] = [
    *[(f"component={r}", component(r), "standard-library") for r in DANGEROUS],
    *[
        (f"env.id={e}", set_path("env.id", e), why)
        for e, why in [
            ("this:Foo-v0", "standard-library"),
            ("os:system", "standard-library"),
            ("code:Interact-v0", "standard-library"),
            ("undeclared_mod_xyz:Env-v0", "not declared"),
            ("a:b:c", "at most one ':'"),
            ("CartPole\x1b[31m-v1", "control character"),
        ]
    ],
    *[
        (f"agent.backend={b}", set_path("agent.backend", b), why)
        for b, why in [
            ("os:system", "standard-library"),
            ("builtins:print", "standard-library"),
            ("undeclared_mod_xyz:BACKEND", "not declared"),
        ]
    ],
    ("code=[subprocess]", set_path("code", ["subprocess"]), "standard-library"),
    ("code=[os.path]", set_path("code", ["os.path"]), "standard-library"),
    ("code=[fullwidth]", set_path("code", ["ｓｕｂｐｒｏｃｅｓｓ"]), "module name"),
]
DOC_CASES: list[tuple[str, Mutation, str]] = [
    ("seed=-1", set_path("train.seed", -1), "greater than or equal to 0"),
    ("threads=1e6", set_path("train.torch_threads", 1000000), "torch_threads must be"),
    ("hidden=[-5]", set_path("reward.hidden_sizes", [-5]), "hidden layer has 1 to"),
    ("hidden=[1e9]", set_path("reward.hidden_sizes", [10**9]), "hidden layer has 1 to"),
    ("lr=inf", set_path("reward.learning_rate", float("inf")), "finite number"),
    ("lr=nan", set_path("reward.learning_rate", float("nan")), "finite number"),
    ("lr=-1", set_path("reward.learning_rate", -1.0), "greater than 0"),
    ("agent_lr=inf", set_path("agent.params.learning_rate", float("inf")), "finite"),
    ("num_envs=1e6", set_path("env.num_envs", 1000000), "less than or equal to 1024"),
    ("steps=0", set_path("train.total_steps", 0), "greater than or equal to 1"),
    ("name=../..", set_path("name", "../../escape"), "run name"),
    ("name=..", set_path("name", ".."), "run name"),
    ("dim=1e8", set_path("metric.dim", 100000000), "less than or equal to 1024"),
    ("reward.dim=0", set_path("reward.dim", 0), "greater than or equal to 1"),
    ("param=1e999", set_path("metric.params.big", float("inf")), "finite"),
]

# ρ templates over the spec's first component name C: constant arithmetic and size limits
AGG_CASES = [
    ("div0", "C + 1/0", "division by zero"),
    ("zero**-1", "C * 0**-1", "division by zero"),
    ("overflow", "C * 10.0**400", "overflows"),
    ("tower", "C + 10**10**10", "exponent"),
    ("power1e308", "power(C, 1e308)", "exponent"),
    ("inf-literal", "C * 1e999", "evaluates to inf"),
    ("950 terms", " + ".join(["C"] * 950), "nested more than"),
    ("3000 minus", "-" * 3000 + "C", "nested too deeply"),
    ("100k minus", "-" * 100_000 + "C", "characters long"),
    ("dunder", "C.__class__", "not allowed"),
    ("dunder-call", "__import__(C)", "dunder"),
    ("lambda", "(lambda: 1)()", "named functions"),
]

# raw text mutations (bombs, encodings): (case id, text → bytes, substring)
BOMB = "a0: &a0 [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"a{i}: &a{i} [*a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}]\n"
    for i in range(1, 12)
)
TEXT_CASES: list[tuple[str, Callable[[str], bytes], str]] = [
    ("alias-bomb-top", lambda t: (BOMB + t).encode(), "aliases"),
    (
        "alias-bomb-params",
        lambda t: t.replace(
            "metric:\n", "metric:\n  params: {p: &p [1, 1], q: [*p, *p]}\n", 1
        ).encode(),
        "aliases",
    ),
    (
        "alias-in-kwargs",
        lambda t: t.replace("env:\n", "env:\n  kwargs: &k {a: 1}\n  extra: *k\n", 1).encode(),
        "aliases",
    ),
    ("merge-key", lambda t: (t + "x: &m {a: 1}\ny:\n  <<: *m\n").encode(), "aliases"),
    ("python-tag", lambda t: (t + "x: !!python/object:os.system ls\n").encode(), "tag"),
    ("custom-tag", lambda t: (t + "x: !evil 3\n").encode(), "tag"),
    ("deep-flow", lambda t: (t + "x: " + "[" * 3000 + "]" * 3000 + "\n").encode(), "nested"),
    (
        "deep-block",
        lambda t: (t + "".join(" " * i + "k:\n" for i in range(300))).encode(),
        "nested",
    ),
    ("long-comment", lambda t: ("#" + "x" * 10_000_000 + "\n" + t).encode(), "larger than"),
    ("latin-1", lambda t: ("# café\n" + t).encode("latin-1", "replace"), "not UTF-8"),
    ("utf-16", lambda t: t.encode("utf-16"), "UTF-16"),
    ("binary", lambda t: bytes(range(256)) * 4, "not UTF-8"),
    ("nul", lambda t: ("\x00" + t).encode(), "control character"),
    ("bell", lambda t: t.replace("metric:", "\x07metric:", 1).encode(), "control character"),
    (
        "escaped-ansi",
        lambda t: (t + 'description: "\\e[2J\\e[31mgotcha"\n').encode(),
        "control character",
    ),
]


def _spec_id(path: Path) -> str:
    return path.stem


def assert_one_located_line(err: SpecError, file: str, expected: str) -> None:
    text = str(err)
    assert "\n" not in text, text
    assert text.startswith(file), text
    assert expected in text, text


@pytest.mark.parametrize("case, mutate, expected", TRUST_CASES, ids=[c[0] for c in TRUST_CASES])
@pytest.mark.parametrize("path", SPECS, ids=_spec_id)
def test_code_references_are_refused(path, case, mutate, expected):
    test_document_mutations_are_refused(path, case, mutate, expected)


@pytest.mark.parametrize("case, mutate, expected", DOC_CASES, ids=[c[0] for c in DOC_CASES])
@pytest.mark.parametrize("path", SAMPLE, ids=_spec_id)
def test_document_mutations_are_refused(path, case, mutate, expected):
    doc = doc_of(path)
    mutate(doc)
    with pytest.raises(SpecError) as err:
        load_spec_text(dump(doc), path.name)
    assert_one_located_line(err.value, path.name, expected)
    assert err.value.line is not None, str(err.value)


@pytest.mark.parametrize("case, template, expected", AGG_CASES, ids=[c[0] for c in AGG_CASES])
@pytest.mark.parametrize("path", SAMPLE, ids=_spec_id)
def test_aggregator_mutations_are_refused(path, case, template, expected):
    doc = doc_of(path)
    doc["metric"]["aggregator"] = template.replace("C", first_component(path))
    with pytest.raises(SpecError) as err:
        load_spec_text(dump(doc), path.name)
    assert_one_located_line(err.value, path.name, expected)
    assert err.value.path == "metric.aggregator", str(err.value)


@pytest.mark.parametrize("case, mutate, expected", TEXT_CASES, ids=[c[0] for c in TEXT_CASES])
@pytest.mark.parametrize("path", SAMPLE, ids=_spec_id)
def test_text_mutations_are_refused(path, case, mutate, expected, tmp_path):
    file = tmp_path / path.name
    file.write_bytes(mutate(path.read_text()))
    with pytest.raises(SpecError) as err:
        load_spec(file)
    assert_one_located_line(err.value, str(file), expected)


def test_params_named_like_a_component_are_refused():
    doc = doc_of(ROOT / "specs/tiny.yaml")
    name = first_component(ROOT / "specs/tiny.yaml")
    doc["metric"]["params"] = {**doc["metric"].get("params", {}), name: 5}
    doc["metric"].pop("catalog", None)
    doc["metric"]["components"] = {name: "sum(reward)"}
    doc["metric"]["aggregator"] = name
    with pytest.raises(SpecError) as err:
        load_spec_text(dump(doc), "tiny.yaml")
    assert err.value.path == f"metric.params.{name}" and "name of a ν component" in str(err.value)


# Memory: every bomb above, and the catalog bomb, loaded in one fresh process (its peak
# resident set is what `check` would pay before refusing).
MEMORY_PROBE = """
import resource, sys
from metricwrap.errors import SpecError
from metricwrap.loader import load_spec_text
base = open(sys.argv[1]).read()
texts = [sys.argv[2] + base, base + "x: " + "[" * 100000 + "]" * 100000 + "\\n",
         "env: {id: CartPole-v1}\\nmetric: {catalog: fairness, params: {dim: 100000000}}\\n",
         "env: {id: CartPole-v1}\\nmetric: {catalog: expected_utility, params: {dim: 1024}}\\n"]
for text in texts:
    try:
        load_spec_text(text, "probe.yaml")
    except SpecError:
        pass
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def test_bombs_stay_small_in_memory():
    out = subprocess.run(
        [sys.executable, "-c", MEMORY_PROBE, str(ROOT / "specs/tiny.yaml"), BOMB],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    peak_kib = int(out.stdout.split()[-1])
    assert peak_kib < 1024 * 1024, f"peak resident set {peak_kib / 1024:.0f} MiB"


def test_yaml_loader_constructs_nothing():
    # the round-trip loader itself never builds Python objects from tags (belt and braces)
    doc = YAML(typ="rt").load("x: !!python/object/apply:os.system [echo hi]\n")
    assert type(doc["x"]).__module__.startswith("ruamel")


BASE = "env: {id: CartPole-v1}\nmetric: {catalog: standard_rl}\n"


@pytest.mark.parametrize(
    "text,where,message",
    [
        (BASE.replace("metric:", "env: {id: CartPole-v1}\nmetric:"), "2:1",
         'found duplicate key "env"'),
        ("env: {id: CartPole-v1}\nmetric:\n  components: {x: 'sum(reward)'}\n  aggregator: x\n",
         "3:19", "metric.components.x: 'x' names the vector of every ν component"),
        ("env: {id: CartPole-v1}\nmetric:\n  components: {a: 'sum(reward)'}\n"
         "  params: {x: 2.0}\n  aggregator: a * x\n", "4:15", "metric.params.x: 'x' names"),
        (BASE.replace("CartPole-v1}", "CartPole-v1, kwargs: {render_mode: 5}}"), "1:24",
         "env.kwargs: render_mode is a name such as 'rgb_array' or null, not 5"),
        (BASE.replace("CartPole-v1}", "CartPole-v1, num_envs: true}"), "1:34",
         "env.num_envs: input should be a valid integer; got True"),
        (BASE.replace("CartPole-v1}", "CartPole-v1, max_episode_steps: '100'}"), "1:43",
         "env.max_episode_steps: input should be a valid integer; got '100'"),
        (BASE + "agent: {params: {num_steps: 1000000000000}}\n", "3:29",
         "agent.params.num_steps: input should be less than or equal to 1000000"),
        (BASE.replace("standard_rl}", "standard_rl, params: {gamma: -5.0}}"), "2:19",
         "gamma must be a number in (0, 1]; got -5.0"),
        ("env: {id: CartPole-v1}\nmetric:\n  components: {a: 'discounted_sum(reward, gamma)'}\n"
         "  params: {gamma: 0.9, gama: 0.5}\n  aggregator: a\n", "4:30",
         "metric.params.gama: no expression uses parameter 'gama'"),
        (BASE + "train: {out: /proc/self}\n", "3:14",
         "train.out: a run directory cannot be made under /proc/"),
        (BASE + "agent: {params: {num_steps: 64, minibatch_size: 129}}\n", "3:49",
         "agent.params.minibatch_size: 129 samples per gradient step are more than a rollout "
         "holds (num_steps 64 × env.num_envs 1 = 64): at most 64"),
        (BASE + "agent: {backend: rsl_rl, params: {num_steps_per_env: 8, num_mini_batches: 9}}\n",
         "3:75", "agent.params.num_mini_batches: 9 minibatches are more than the 8 samples"),
    ],
)  # fmt: skip
def test_hostile_values_are_located_refusals(text, where, message):
    with pytest.raises(SpecError) as err:
        load_spec_text(text, "h.yaml")
    assert str(err.value).startswith(f"h.yaml:{where}:") and message in str(err.value)
