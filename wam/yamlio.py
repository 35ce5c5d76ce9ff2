"""The one YAML reader for every file kind: configs, presets, sweeps, ablations, report definitions.

`read_yaml(path)` -> (data, lines): data as a safe loader builds it, and `lines`, which maps
every key path such as ("variants", 1, "delta", "loss.vis") to its 1-based line, so later
validation errors can point into the file. Refused, each with a one-line YamlFileError that
names the file (and the line where there is one), before anything is built from the file:

- files that are not UTF-8 text, or larger than MAX_BYTES;
- syntax errors (line and column);
- a key that appears twice in one mapping (both lines named);
- documents that would expand to more than MAX_NODES nodes once their aliases are followed
  (a "billion laughs" document builds an exponentially large structure out of a few lines),
  or that hold more than MAX_ALIASES aliases; nothing we read needs more than the odd
  shared block.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

KeyPath = tuple[Any, ...]
MAX_BYTES = 1_000_000
MAX_ALIASES = 100
MAX_NODES = 100_000


class YamlFileError(ValueError):
    """A YAML file that cannot be read; the message names the file (and the line)."""


class _Loader(yaml.SafeLoader):
    """SafeLoader that counts alias events and refuses duplicate mapping keys."""

    def __init__(self, stream: str):
        super().__init__(stream)
        self.aliases = 0

    def compose_node(self, parent, index):  # noqa: ANN001 - PyYAML's signature
        if self.check_event(yaml.AliasEvent):
            self.aliases += 1
            if self.aliases > MAX_ALIASES:
                mark = self.peek_event().start_mark
                raise yaml.YAMLError(
                    f"line {mark.line + 1}: more than {MAX_ALIASES} aliases (an entity-expansion document?)"
                )
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):  # noqa: ANN001 - PyYAML's signature
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if not isinstance(key, (str, int, float, bool)):
                continue  # unhashable keys fail in PyYAML's own check
            line = key_node.start_mark.line + 1
            if key in seen:
                raise yaml.YAMLError(f"duplicate key {key!r} on lines {seen[key]} and {line}")
            seen[key] = line
        return super().construct_mapping(node, deep)


def describe_yaml_error(exc: yaml.YAMLError) -> str:
    """' line 3, column 7: invalid YAML (...)' from a PyYAML error, for messages after a path."""
    mark = getattr(exc, "problem_mark", None)
    where = f" line {mark.line + 1}, column {mark.column + 1}:" if mark else ""
    problem = getattr(exc, "problem", None) or str(exc)
    return f"{where} invalid YAML ({problem})"


def read_text(path: Path) -> str:
    """The file's text; YamlFileError for unreadable, oversized or non-UTF-8 files."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise YamlFileError(f"{path}: cannot read the file ({exc.strerror})") from None
    if len(raw) > MAX_BYTES:
        raise YamlFileError(f"{path}: {len(raw)} bytes, more than the {MAX_BYTES} a YAML file may have")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise YamlFileError(
            f"{path}: not UTF-8 text (byte {exc.start} is {raw[exc.start]:#04x}); save it as UTF-8"
        ) from None


def read_yaml(path: str | Path) -> tuple[Any, dict[KeyPath, int]]:
    """(data, key lines) of a YAML file; see the module docstring for what is refused."""
    path = Path(path)
    text = read_text(path)
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is not None and expanded_size(node) > MAX_NODES:
            raise yaml.YAMLError(
                f"the document expands to more than {MAX_NODES} nodes once its aliases are "
                "followed (an entity-expansion document?)"
            )
        data = loader.construct_document(node) if node is not None else None
    except yaml.YAMLError as exc:
        raise YamlFileError(f"{path}:{describe_yaml_error(exc)}") from None
    finally:
        loader.dispose()
    lines: dict[KeyPath, int] = {}
    if node is not None:
        _walk(node, (), lines, set())
    return data, lines


def expanded_size(node: yaml.Node, memo: dict[int, int] | None = None) -> int:
    """Number of nodes of the document tree with every alias expanded (memoised per node)."""
    memo = {} if memo is None else memo
    if id(node) in memo:
        return memo[id(node)]
    memo[id(node)] = 1  # a cycle counts once
    children = (
        [n for pair in node.value for n in pair]
        if isinstance(node, yaml.MappingNode)
        else node.value
        if isinstance(node, yaml.SequenceNode)
        else []
    )
    memo[id(node)] = 1 + sum(expanded_size(child, memo) for child in children)
    return memo[id(node)]


def read_mapping(path: str | Path, what: str = "a mapping") -> tuple[dict[str, Any], dict[KeyPath, int]]:
    """read_yaml for files whose top level must be a mapping (an empty file is {})."""
    data, lines = read_yaml(path)
    if data is None:
        return {}, lines
    if not isinstance(data, dict):
        raise YamlFileError(f"{path}: expected {what} at the top level, got {type(data).__name__}")
    return data, lines


def _walk(node: yaml.Node, prefix: KeyPath, lines: dict[KeyPath, int], seen: set[int]) -> None:
    """Record the line of every key path; a node reached again through an alias is not re-walked."""
    lines.setdefault(prefix, node.start_mark.line + 1)
    if id(node) in seen:
        return
    seen.add(id(node))
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            path = prefix + (key_node.value,)
            lines[path] = key_node.start_mark.line + 1
            _walk(value_node, path, lines, seen)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _walk(item, prefix + (i,), lines, seen)


def line_of(lines: dict[KeyPath, int], path: KeyPath) -> int | None:
    """The line of the deepest known prefix of `path` (None when nothing matches)."""
    for end in range(len(path), -1, -1):
        if tuple(path[:end]) in lines:
            return lines[tuple(path[:end])]
    return None


def where(path: Path, lines: dict[KeyPath, int], key: KeyPath) -> str:
    """'sweeps/x.yaml line 12' for error messages."""
    line = line_of(lines, key)
    return f"{path} line {line}" if line else str(path)
