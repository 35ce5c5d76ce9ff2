"""Which tests a mutant runs, from a baseline that recorded which tests execute each line.

A mutant inside a function body runs the tests that execute its line. Code that runs at import
(module and class bodies, def lines, decorators) runs before any test, so its own line tells
nothing; there a mutant runs
- in an assignment to names (a module constant, an attribute of a plain class): the tests that
  execute a line naming one of them under wam/ (`PITCH`, `self.pitch`, `getattr(x, "pitch")`:
  names and words in strings, not comments or docstrings), and every test of a test file whose
  text names one; every test of the set when a line naming one runs at import itself
  (`LIMIT = 2 * LEAD`, a default `lead=LEAD`), or when the class is a dataclass, a pydantic
  model, an enum or a named tuple (their fields are read without naming them: asdict, dumps);
- in a def line (a default argument): the tests that execute a line of the function's body;
- anywhere else (decorators, class headers, imports): every test of the set.
A name that is only reached by a string built at run time (getattr(x, f"{k}_dim")) is missed:
such a mutant runs too few tests and may survive where every test would kill it, never the
other way round.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

from _mutants import Mutant

# bases whose class-level assignments are fields read without naming them
_FIELD_BASES = {"BaseModel", "NamedTuple", "TypedDict", "Enum", "IntEnum", "StrEnum", "Flag", "IntFlag"}
_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


@dataclass
class Baseline:
    order: list[str]  # test ids in pytest's order (failing ones left out)
    seconds: dict[str, float]
    lines: dict[str, dict[int, set[str]]] = field(default_factory=dict)  # file -> executed line -> test ids
    file_seconds: dict[str, float] = field(default_factory=dict)  # test file -> median seconds of its tests

    def restricted(self, paths: tuple[str, ...]) -> Baseline:
        """This baseline as if it had run only the tests under `paths` (test files or folders):
        one run over several modules' test sets serves each of them."""

        def kept(test: str) -> bool:
            file = test.split("::")[0]
            return any(file == p or file.startswith(p.rstrip("/") + "/") for p in paths)

        def narrowed(by_line: dict[int, set[str]]) -> dict[int, set[str]]:
            # a line only other tests execute is not executed here; an empty set stays (it ran at import)
            kept_ids = {n: {t for t in ids if kept(t)} for n, ids in by_line.items()}
            return {n: ids for n, ids in kept_ids.items() if ids or not by_line[n]}

        lines = {f: narrowed(by) for f, by in self.lines.items()}
        files = {f: s for f, s in self.file_seconds.items() if kept(f)}
        return Baseline([t for t in self.order if kept(t)], self.seconds, lines, files)


def top_level_lines(text: str) -> set[int]:
    """Lines that run at import: outside every function body (defs, defaults and decorators included)."""
    inside: set[int] = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inside.update(range(node.body[0].lineno, node.end_lineno + 1))
    return set(range(1, text.count("\n") + 2)) - inside


def _first_line(node: ast.stmt) -> int:
    """A statement's first line, decorators included."""
    return min([node.lineno, *(d.lineno for d in getattr(node, "decorator_list", ()))])


class _Parsed:
    """One source file: its statements, its top-level lines and where each word occurs."""

    def __init__(self, text: str):
        self.text = text
        self.tree = ast.parse(text)
        self.top_level = top_level_lines(text)
        self.parent: dict[ast.AST, ast.AST] = {}
        for node in ast.walk(self.tree):
            for child in ast.iter_child_nodes(node):
                self.parent[child] = node
        self.statements = [n for n in ast.walk(self.tree) if isinstance(n, ast.stmt)]
        self._innermost: dict[int, ast.stmt] = {}
        for node in sorted(self.statements, key=lambda n: _first_line(n) - n.end_lineno):  # widest first
            for line in range(_first_line(node), node.end_lineno + 1):
                self._innermost[line] = node

    def statement_at(self, line: int) -> ast.stmt | None:
        """The innermost statement holding `line` (a decorator belongs to its def or class)."""
        return self._innermost.get(line)

    def statement_line(self, line: int) -> int:
        """What line coverage records for `line`: the first line of its innermost statement."""
        node = self.statement_at(line)
        return line if node is None else _first_line(node)

    @cached_property
    def words(self) -> dict[str, set[int]]:
        """word -> physical lines where it is a name or a word of a string; imports, comments and
        docstrings left out."""
        skipped: set[int] = set()
        for node in self.statements:
            docstring = isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
            if docstring or isinstance(node, (ast.Import, ast.ImportFrom)):
                skipped.update(range(node.lineno, node.end_lineno + 1))
        found: dict[str, set[int]] = {}
        for tok in tokenize.generate_tokens(io.StringIO(self.text).readline):
            if tok.start[0] in skipped:
                continue
            if tok.type == tokenize.NAME:
                found.setdefault(tok.string, set()).add(tok.start[0])
            elif tok.type == tokenize.STRING:
                for offset, piece in enumerate(tok.string.split("\n")):
                    for word in _WORD.findall(piece):
                        found.setdefault(word, set()).add(tok.start[0] + offset)
        return found


class Selector:
    """select(mutant) -> the tests to run for it; None when no test executes its line (or
    imports its file). Order: the mutated module's own test file first (test_<module>.py, the
    likeliest to fail), then the files with the quickest tests (a killed mutant stops at its
    first failure), pytest's order within a file (module fixtures are set up once)."""

    def __init__(self, base: Baseline, read: Callable[[str], str]):
        self.base, self.read = base, read
        self._parsed: dict[str, _Parsed] = {}
        self._texts: dict[str, str] = {}
        self.test_files = list(dict.fromkeys(t.split("::")[0] for t in base.order))

    def parsed(self, path: str) -> _Parsed:
        if path not in self._parsed:
            self._parsed[path] = _Parsed(self.read(path))
        return self._parsed[path]

    def select(self, mutant: Mutant) -> list[str] | None:
        executed = self.base.lines.get(mutant.path)
        if executed is None:
            return None  # no test imports the file
        line = mutant.statement_line
        if line in self.parsed(mutant.path).top_level:
            ids = self._at_import(mutant)
        elif executed.get(line) == set():
            ids = set(self.base.order)  # ran only while the tests were being imported
        else:
            ids = executed.get(line) or set()
        chosen = [t for t in self.base.order if t in ids]
        if not chosen:
            return None
        mirrored = f"test_{mutant.path.rsplit('/', 1)[-1]}"
        rank = {f: i for i, f in enumerate(dict.fromkeys(t.split("::")[0] for t in chosen))}

        def key(test: str) -> tuple:
            file = test.split("::")[0]
            return (not file.endswith("/" + mirrored), self.base.file_seconds[file], rank[file])

        return sorted(chosen, key=key)

    def _at_import(self, mutant: Mutant) -> set[str]:
        src = self.parsed(mutant.path)
        node = src.statement_at(mutant.line)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and mutant.line >= node.lineno:
            executed = self.base.lines[mutant.path]
            body = range(node.body[0].lineno, node.end_lineno + 1)
            return {t for n in body for t in executed.get(n, ())}
        names = _assigned_names(node)
        owner = src.parent.get(node)
        if names and (not isinstance(owner, ast.ClassDef) or self._plain(owner)):
            return self._naming(names, mutant.path, node)
        return set(self.base.order)

    def _plain(self, cls: ast.ClassDef, seen: frozenset[str] = frozenset()) -> bool:
        """Neither decorated (dataclass) nor derived, through classes of the measured files, from
        a base whose class attributes are fields."""
        if cls.decorator_list:
            return False
        for base in cls.bases:
            name = ast.unparse(base).split(".")[-1]
            ancestors = [] if name in seen else self._classes.get(name, [])
            if name in _FIELD_BASES or not all(self._plain(c, seen | {name}) for c in ancestors):
                return False
        return True

    @cached_property
    def _classes(self) -> dict[str, list[ast.ClassDef]]:
        found: dict[str, list[ast.ClassDef]] = {}
        for path in self.base.lines:
            for node in self.parsed(path).statements:
                if isinstance(node, ast.ClassDef):
                    found.setdefault(node.name, []).append(node)
        return found

    def _naming(self, names: set[str], path: str, definition: ast.stmt) -> set[str]:
        ids: set[str] = set()
        for other, executed in self.base.lines.items():
            src = self.parsed(other)
            for physical in set().union(*(src.words.get(n, set()) for n in names)):
                if other == path and definition.lineno <= physical <= definition.end_lineno:
                    continue  # the definition itself
                if physical in src.top_level:
                    if _redefines(src.statement_at(physical), names):
                        continue  # another class's or module's own value (an override), not a use
                    return set(self.base.order)  # used at import: its effect reaches further
                ids |= executed.get(src.statement_line(physical), set())
        pattern = re.compile(r"\b(" + "|".join(map(re.escape, sorted(names))) + r")\b")
        naming_files = {f for f in self.test_files if pattern.search(self._test_text(f))}
        return ids | {t for t in self.base.order if t.split("::")[0] in naming_files}

    def _test_text(self, path: str) -> str:
        if path not in self._texts:
            self._texts[path] = self.read(path)
        return self._texts[path]


def _redefines(node: ast.stmt | None, names: set[str]) -> bool:
    """Whether `node` assigns one of `names` a value that does not use them (`pitch = 0.002`)."""
    if not _assigned_names(node) & names or node.value is None:
        return False
    return not any(isinstance(n, ast.Name) and n.id in names for n in ast.walk(node.value))


def _assigned_names(node: ast.stmt | None) -> set[str]:
    """The plain names an assignment binds (`A = ...`, `A: int = ...`, `A, B = ...`); empty otherwise."""
    if isinstance(node, ast.Assign):
        targets = node.targets
    elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
        targets = [node.target]
    else:
        return set()
    names: set[str] = set()
    for target in targets:
        elements = target.elts if isinstance(target, (ast.Tuple, ast.List)) else [target]
        if not all(isinstance(e, ast.Name) for e in elements):
            return set()
        names.update(e.id for e in elements)
    return names
