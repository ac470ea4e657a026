"""The generated reference of ``docs/authoring-specs.md``: every reducer, function, field of a
trajectory, catalog metric, spec field and built-in backend's ``agent.params``, from the
registries and the Pydantic models.

``python -m metricwrap.reference`` rewrites the section between the markers; a test fails when
the committed file is stale.
"""

from __future__ import annotations

import inspect
import sys
import types
import typing
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from .expr import FIELDS, FUNCTIONS, REDUCERS
from .metrics import CATALOG
from .spec import Spec

BEGIN = "<!-- BEGIN GENERATED REFERENCE (python -m metricwrap.reference) -->"
END = "<!-- END GENERATED REFERENCE -->"
DOC = Path(__file__).resolve().parents[1] / "docs" / "authoring-specs.md"


def _type_name(ann: Any) -> str:
    return _type_text(ann).replace("|", "\\|")


def _type_text(ann: Any) -> str:
    """A readable type: ``list[int]``, not the ``Annotated[...]`` constraints pydantic keeps."""
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if ann is type(None):
        return "None"
    if origin is typing.Annotated:
        return _type_text(args[0])
    if origin is typing.Literal:
        return f"Literal[{', '.join(map(repr, args))}]"
    if origin in (typing.Union, types.UnionType):
        return " | ".join(_type_text(a) for a in args)
    if origin is not None:
        return f"{getattr(origin, '__name__', str(origin))}[{', '.join(map(_type_text, args))}]"
    if isinstance(ann, type):
        return ann.__name__
    return str(ann).replace("typing.", "")


def _models(model: type[BaseModel], prefix: str, out: list[str]) -> None:
    for name, field in model.model_fields.items():
        path = f"{prefix}{name}"
        ann = field.annotation
        default = (
            "required"
            if field.is_required()
            else (repr(field.default_factory()) if field.default_factory else repr(field.default))
        )
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            out.append(f"| `{path}` | section | | {(ann.__doc__ or '').strip().splitlines()[0]} |")
            _models(ann, path + ".", out)
            continue
        desc = (field.description or "").replace("|", "\\|")
        out.append(f"| `{path}` | `{_type_name(ann)}` | `{default}` | {desc} |")
        item = typing.get_args(ann)[0] if typing.get_origin(ann) is list else None
        if isinstance(item, type) and issubclass(item, BaseModel):  # a list of sections
            _models(item, path + "[].", out)


def generate() -> str:
    lines = [
        "## Reference",
        "",
        "### Reducers (ν components only)",
        "",
        "| reducer | meaning |",
        "|---|---|",
    ]
    lines += [f"| `{r.signature}` | {r.doc} |" for r in REDUCERS.values()]
    lines += ["", "### Functions (ν and ρ)", "", "| function | meaning |", "|---|---|"]
    lines += [f"| `{f.signature}` | {f.doc} |" for f in FUNCTIONS.values()]
    lines += [
        "",
        "Operators: `+ - * / **`, comparisons `< <= > >= == !=` (1 or 0), constant "
        "subscripts `x[0]`, list literals of constants `[0.5, 0.3]`.",
        "",
        "### Per-step fields of a trajectory",
        "",
        "| field | meaning |",
        "|---|---|",
    ]
    lines += [f"| `{k}` | {v} |" for k, v in FIELDS.items()]
    lines += [
        "",
        "### Catalog metrics (`metric.catalog`)",
        "",
        "| name | parameters | meaning |",
        "|---|---|---|",
    ]
    for name, fn in CATALOG.items():
        params = ", ".join(
            f"{p.name}={p.default!r}" for p in inspect.signature(fn).parameters.values()
        )
        doc = " ".join((fn.__doc__ or "").split())
        lines.append(f"| `{name}` | `{params}` | {doc} |")
    lines += [
        "",
        "### Spec fields",
        "",
        "| field | type | default | meaning |",
        "|---|---|---|---|",
    ]
    _models(Spec, "", lines)
    lines += ["", "### Agent backends (`agent.backend`, `agent.params`)", ""]
    for backend in _builtin_backends():
        lines += [
            f"#### `{backend.name}`",
            "",
            f"{backend.description}. `agent.params`:",
            "",
            "| field | type | default | meaning |",
            "|---|---|---|---|",
        ]
        _models(backend.config_model, "agent.params.", lines)
        lines.append("")
    lines.pop()
    return "\n".join(lines) + "\n"


def _builtin_backends() -> list[Any]:
    """The backends metricwrap ships (not installed plugins: the reference must not depend on
    what else is installed); their modules import their libraries lazily."""
    from .agents.ppo import BACKEND as PPO
    from .agents.rsl_rl import BACKEND as RSL_RL
    from .agents.sac import BACKEND as SAC

    return [PPO, SAC, RSL_RL]


def render(text: str) -> str:
    """``text`` with its generated section replaced by the current reference."""
    head, _, rest = text.partition(BEGIN)
    _, _, tail = rest.partition(END)
    return f"{head}{BEGIN}\n{generate()}{END}{tail}"


if __name__ == "__main__":
    DOC.write_text(render(DOC.read_text()))
    sys.stdout.write(f"wrote {DOC}\n")
