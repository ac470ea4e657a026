"""Bounded reading of YAML documents (specs, search spaces, overrides).

A spec may come from anyone, so reading one must cost little whatever it holds. Before the
YAML is composed into a document, the text is checked against bounds that no real spec comes
near, each refusal a located :class:`~metricwrap.errors.SpecError`:

- at most :data:`MAX_BYTES` bytes, decoded as UTF-8 (a UTF-8 byte-order mark is allowed; a
  UTF-16/32 file or undecodable bytes are named with their line and column);
- no control characters other than tab and newline (in the text, or written as escapes in a
  double-quoted string): they reach terminals and file names;
- no aliases (``*name``, and so no ``<<: *name`` merges): an alias "bomb" of a few hundred
  bytes expands to gigabytes once the document is turned into plain values;
- no tags other than YAML's standard ones (``!!str``, ``!!int``, ``!!map``, ...): nothing is
  constructed from a tag;
- nesting at most :data:`MAX_DEPTH` mappings/sequences deep (the composer recurses).

The document is composed once and the node graph checked before anything is constructed.

Example:
    >>> load_yaml("a: 1\\nb: [1, 2]\\n", "ok.yaml")["b"]
    [1, 2]
    >>> try:
    ...     load_yaml("a: &x [1]\\nb: *x\\n", "bomb.yaml")
    ... except Exception as err:
    ...     print(err)
    bomb.yaml:1:4: YAML aliases (*x) are not allowed in a spec: write the value out
"""

from __future__ import annotations

import codecs
import unicodedata
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq
from ruamel.yaml.error import MarkedYAMLError, YAMLError
from ruamel.yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode
from ruamel.yaml.scalarstring import DoubleQuotedScalarString, SingleQuotedScalarString

from .errors import SpecError

MAX_BYTES = 256 * 1024  # the shipped specs are under 2 KiB
MAX_DEPTH = 32
# YAML 1.2's core and 1.1's standard types (what an untagged value resolves to); anything
# else (!!python/object..., !custom) is refused.
_CORE_TAGS = {
    f"tag:yaml.org,2002:{t}"
    for t in (
        "str",
        "int",
        "float",
        "bool",
        "null",
        "map",
        "seq",
        "timestamp",
        "merge",
        "binary",
        "set",
        "omap",
        "pairs",
        "value",
    )
}
_ALLOWED_CONTROLS = {"\t", "\n", "\r"}


def read_text(path: str | Path, what: str = "spec") -> str:
    """The UTF-8 text of ``path``, read only if it is at most :data:`MAX_BYTES` bytes."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as err:
        raise SpecError(f"cannot read {what}: {err.strerror}", file=str(path)) from None
    return decode(data, str(path), what)


def decode(data: bytes, file: str, what: str = "spec") -> str:
    """UTF-8 ``data`` → text; a file too large, in UTF-16/32 or not UTF-8 is a located error."""
    if len(data) > MAX_BYTES:
        raise SpecError(
            f"the {what} file is larger than {MAX_BYTES // 1024} KiB; a {what} is a short "
            f"text file (is this the right file?)",
            file=file,
        )
    for bom, name in (
        (codecs.BOM_UTF32_LE, "UTF-32"),
        (codecs.BOM_UTF32_BE, "UTF-32"),
        (codecs.BOM_UTF16_LE, "UTF-16"),
        (codecs.BOM_UTF16_BE, "UTF-16"),
    ):
        if data.startswith(bom):
            raise SpecError(f"the {what} is encoded as {name}; save it as UTF-8", file=file)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        col = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
        raise SpecError(
            f"the {what} is not UTF-8 text (byte 0x{data[err.start]:02x}); save it as UTF-8",
            file=file,
            line=line,
            col=col,
        ) from None


def _control(text: str) -> str | None:
    return next(
        (c for c in text if c not in _ALLOWED_CONTROLS and unicodedata.category(c) in ("Cc", "Cs")),
        None,
    )


def load_yaml(text: str, file: str, what: str = "spec") -> Any:
    """Compose ``text`` once, check the node graph against the bounds, then construct it
    (ruamel.yaml round-trip types, with positions). Raises a located SpecError."""
    if len(text.encode("utf-8", "surrogatepass")) > MAX_BYTES:
        raise SpecError(f"the {what} is larger than {MAX_BYTES // 1024} KiB", file=file)
    bad = _control(text)
    if bad is not None:
        at = text.index(bad)
        line, col = text.count("\n", 0, at) + 1, at - (text.rfind("\n", 0, at) + 1) + 1
        raise SpecError(
            f"the {what} contains the control character {bad!r}; remove it",
            file=file,
            line=line,
            col=col,
        )
    _check_flow_depth(text, file, what)
    y = YAML(typ="rt")
    y.preserve_quotes = True
    try:
        root = y.compose(text)
    except MarkedYAMLError as err:
        raise yaml_error(err, file) from None
    except YAMLError as err:  # a reader error carries no mark
        raise SpecError(f"invalid YAML: {err}", file=file) from None
    except RecursionError:  # block nesting: indentation alone can go deep
        raise SpecError(
            f"nested more than {MAX_DEPTH} levels deep; a {what} is a shallow document", file=file
        ) from None
    if root is None:
        return None
    _check_nodes(root, file, what)
    try:
        return y.constructor.construct_document(root)
    except MarkedYAMLError as err:  # a key given twice in one mapping
        raise yaml_error(err, file) from None


def _check_nodes(root: Node, file: str, what: str) -> None:
    # Iterative: the graph may be deep or (through aliases) shared; a node met twice is an
    # alias, refused before construction expands it.
    seen: set[int] = set()
    stack: list[tuple[Node, int]] = [(root, 1)]
    while stack:
        node, depth = stack.pop()
        mark = node.start_mark
        where = {"file": file, "line": mark.line + 1, "col": mark.column + 1}
        if id(node) in seen:
            raise SpecError(
                f"YAML aliases (*{node.anchor or '...'}) are not allowed in a {what}: write "
                f"the value out",
                **where,
            )
        seen.add(id(node))
        tag = str(getattr(node.tag, "value", node.tag))
        if tag not in _CORE_TAGS:
            raise SpecError(
                f"YAML tag {tag} is not allowed in a {what} (nothing is constructed from "
                f"tags); remove it",
                **where,
            )
        if isinstance(node, ScalarNode):
            bad = _control(node.value)
            if bad is not None:
                raise SpecError(
                    f"a value contains the control character {bad!r}; remove it", **where
                )
            continue
        if depth > MAX_DEPTH:
            raise SpecError(
                f"nested more than {MAX_DEPTH} levels deep; a {what} is a shallow document",
                **where,
            )
        if isinstance(node, MappingNode):
            stack.extend((part, depth + 1) for pair in reversed(node.value) for part in pair)
        elif isinstance(node, SequenceNode):
            stack.extend((item, depth + 1) for item in reversed(node.value))


def _check_flow_depth(text: str, file: str, what: str) -> None:
    # A linear pre-scan of [ { nesting (comments skipped, quotes not: conservative): the
    # scanner's cost on thousands of open brackets is paid before the parser sees the depth.
    depth, line, col, comment = 0, 1, 0, False
    for c in text:
        col += 1
        if c == "\n":
            line, col, comment = line + 1, 0, False
        elif comment:
            continue
        elif c == "#":
            comment = True
        elif c in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                raise SpecError(
                    f"nested more than {MAX_DEPTH} levels deep; a {what} is a shallow document",
                    file=file,
                    line=line,
                    col=col,
                )
        elif c in "]}":
            depth = max(depth - 1, 0)


def yaml_error(err: MarkedYAMLError, file: str) -> SpecError:
    """A ruamel.yaml parse error as a located SpecError."""
    mark = err.problem_mark or err.context_mark
    return SpecError(
        f"invalid YAML: {err.problem or err.context}",
        file=file,
        line=mark.line + 1 if mark else None,
        col=mark.column + 1 if mark else None,
    )


@dataclass
class SpecSource:
    """The loaded YAML document with positions, for locating errors by field path."""

    file: str
    doc: Any

    def locate(
        self, path: Sequence[str | int], col_in_value: int | None = None
    ) -> tuple[int | None, int | None]:
        """1-based (line, col) of the value at ``path``, or of its nearest present parent.

        ``col_in_value`` (1-based, within a string value) points inside an expression.
        """
        node, pos = self.doc, None
        for i, part in enumerate(path):
            last = i == len(path) - 1
            if isinstance(node, CommentedMap) and part in node:
                value = node[part]
                if not _has_position(node, part):  # set by an override: not in the file
                    node = value
                    continue
                scalar = not isinstance(value, (CommentedMap, CommentedSeq))
                pos = node.lc.value(part) if (last and scalar) else node.lc.key(part)
                if last and scalar and col_in_value is not None and isinstance(value, str):
                    quoted = isinstance(value, (DoubleQuotedScalarString, SingleQuotedScalarString))
                    pos = (pos[0], pos[1] + col_in_value - 1 + int(quoted))
                node = value
            elif isinstance(node, CommentedSeq) and isinstance(part, int) and part < len(node):
                pos, node = node.lc.item(part), node[part]
            # otherwise a union tag or a missing key: keep the parent's position
        return (None, None) if pos is None else (pos[0] + 1, pos[1] + 1)

    def key_position(self, path: Sequence[str | int]) -> tuple[int | None, int | None]:
        """1-based position of the *key* at the end of ``path`` (for unknown fields)."""
        node = self.doc
        for part in path[:-1]:
            if isinstance(node, CommentedMap) and part in node:
                node = node[part]
            elif isinstance(node, CommentedSeq) and isinstance(part, int) and part < len(node):
                node = node[part]
        last = path[-1] if path else None
        if isinstance(node, CommentedMap) and last in node and _has_position(node, last):
            line, col = node.lc.key(last)
            return line + 1, col + 1
        return self.locate(path[:-1])

    def unknown_field(
        self, path: Sequence[str | int], allowed: Iterable[str] | None, what: str = "field"
    ) -> SpecError:
        """An ``extra="forbid"`` error at the offending key, listing what is expected."""
        line, col = self.key_position(path)
        expected = f" (expected one of: {', '.join(allowed)})" if allowed is not None else ""
        return SpecError(
            f"unknown {what} '{path[-1]}'{expected}",
            file=self.file,
            line=line,
            col=col,
            path=".".join(map(str, path)),
        )

    def error(
        self, path: Sequence[str | int], message: str, col_in_value: int | None = None
    ) -> SpecError:
        """A located error at ``path``; a value an override set (``--set``, keyword overrides)
        is not in the file: the message says so and points at no line of it."""
        dotted = ".".join(str(p) for p in path) or None
        overridden = self.overridden(path)
        if overridden is not None:
            return SpecError(
                f"{message} (the value given by --set {overridden}, not in the file)",
                file=self.file,
                path=dotted,
            )
        line, col = self.locate(path, col_in_value)
        return SpecError(message, file=self.file, line=line, col=col, path=dotted)

    def overridden(self, path: Sequence[str | int]) -> str | None:
        """The dotted key of the first mapping along ``path`` that an override set (it has no
        position in the file), or None: every key of the path is the file's."""
        node = self.doc
        for i, part in enumerate(path):
            if not (isinstance(node, CommentedMap) and part in node):
                return None
            if not _has_position(node, part):
                return ".".join(str(p) for p in path[: i + 1])
            node = node[part]
        return None


def _has_position(node: CommentedMap, key: Any) -> bool:
    return key in (node.lc.data or {})
