"""Mutant generation for benchmarks/mutation.py: small, realistic one-token bugs, from the AST.

Each mutant replaces one span of the source text (so everything else, comments and layout
included, stays as it was) and must still compile to a different AST. Operators:

    compare     == <-> !=, < -> <=, <= -> <, > -> >=, >= -> >, in <-> not in, is <-> is not
    binop       + <-> -, * <-> /, // -> /, ** -> *, & <-> |, += <-> -= (and the other augmented forms)
    boolop      and <-> or
    unary       `not x` -> `x`, `-x` -> `x`
    number      int n -> n + 1, float x -> 2x (0.0 -> 1.0)
    bool        True <-> False
    string      a string compared with ==, !=, in, ... -> "XX" + s + "XX"
    call        max <-> min, any <-> all, int(a op b) <-> round(a op b), .max() <-> .min(),
                .amax <-> .amin, .argmax <-> .argmin
    statement   a call used as a statement (`optimizer.step()`) -> `pass`
    loop        break <-> continue

Not mutated: docstrings and other strings, f-strings, annotations, `__all__`, imports, and
lines marked `# pragma: no mutate`. Module- and class-level constants ARE mutated (this
code keeps its thresholds there: MAX_PENETRATION, _STATUS_RANK, ...).
"""

from __future__ import annotations

import ast
import bisect
import difflib
import io
import tokenize
from dataclasses import dataclass, replace

COMPARE = {
    ast.Eq: "!=",
    ast.NotEq: "==",
    ast.Lt: "<=",
    ast.LtE: "<",
    ast.Gt: ">=",
    ast.GtE: ">",
    ast.In: "not in",
    ast.NotIn: "in",
    ast.Is: "is not",
    ast.IsNot: "is",
}
COMPARE_TOKENS = {
    ast.Eq: "==",
    ast.NotEq: "!=",
    ast.Lt: "<",
    ast.LtE: "<=",
    ast.Gt: ">",
    ast.GtE: ">=",
    ast.In: "in",
    ast.NotIn: "not in",
    ast.Is: "is",
    ast.IsNot: "is not",
}
BINOP = {
    ast.Add: ("+", "-"),
    ast.Sub: ("-", "+"),
    ast.Mult: ("*", "/"),
    ast.Div: ("/", "*"),
    ast.FloorDiv: ("//", "/"),
    ast.Pow: ("**", "*"),
    ast.BitAnd: ("&", "|"),
    ast.BitOr: ("|", "&"),
}
BOOLOP = {ast.And: ("and", "or"), ast.Or: ("or", "and")}
CALLS = {"max": "min", "min": "max", "any": "all", "all": "any", "int": "round", "round": "int"}
METHODS = {"max": "min", "min": "max", "amax": "amin", "amin": "amax", "argmax": "argmin", "argmin": "argmax"}
PRAGMA = "pragma: no mutate"


@dataclass(frozen=True)
class Mutant:
    """One mutant of one file: source[start:end] (character offsets) becomes `replacement`.
    line: where the change is; statement_line: the first line of the statement holding it
    (what line coverage records for a statement over several lines); place: where it is by
    name, "<scope>:<operator>:<n>" (see `mutants`), so that its id outlives edits elsewhere."""

    path: str
    line: int
    operator: str
    start: int
    end: int
    replacement: str
    statement_line: int
    place: str

    @property
    def id(self) -> str:
        """path:scope:operator:n, e.g. wam/sim/experts/base.py:upright:number:2."""
        return f"{self.path}:{self.place}"

    def apply(self, source: str) -> str:
        return source[: self.start] + self.replacement + source[self.end :]

    def change(self, source: str) -> str:
        """The changed lines only, as "-old" and "+new" lines (no context): what a review of the
        mutant judged, unchanged by edits elsewhere in the file."""
        old, new = source.splitlines(keepends=True), self.apply(source).splitlines(keepends=True)
        lines = difflib.unified_diff(old, new, n=0)
        return "".join(line for line in lines if line[:1] in "-+" and line[:3] not in ("---", "+++"))

    def diff(self, source: str) -> str:
        """A unified diff of the mutated lines (one line of context)."""
        old, new = source.splitlines(keepends=True), self.apply(source).splitlines(keepends=True)
        return "".join(difflib.unified_diff(old, new, self.path, self.path + " (mutant)", n=1))


class _Source:
    """Offsets and tokens of one file: ast positions (UTF-8 bytes) -> character offsets."""

    def __init__(self, text: str):
        self.text = text
        self.lines = text.splitlines(keepends=True)
        self.line_starts = [0]
        for line in self.lines:
            self.line_starts.append(self.line_starts[-1] + len(line))
        self.tokens = [
            (self.offset_chars(*t.start), self.offset_chars(*t.end), t.string)
            for t in tokenize.generate_tokens(io.StringIO(text).readline)
            if t.type in (tokenize.OP, tokenize.NAME)
        ]
        self.token_starts = [t[0] for t in self.tokens]

    def offset_chars(self, line: int, col: int) -> int:
        return self.line_starts[line - 1] + col

    def offset(self, line: int, byte_col: int) -> int:
        """Absolute character offset of an ast (line, UTF-8 byte column) position."""
        raw = self.lines[line - 1].encode("utf-8")[:byte_col]
        return self.line_starts[line - 1] + len(raw.decode("utf-8", errors="ignore"))

    def span(self, node: ast.AST) -> tuple[int, int]:
        return self.offset(node.lineno, node.col_offset), self.offset(node.end_lineno, node.end_col_offset)

    def find(self, words: str, lo: int, hi: int) -> tuple[int, int] | None:
        """Span of the token sequence `words` ("not in" is two tokens) between offsets lo and hi."""
        want = words.split()
        i = bisect.bisect_left(self.token_starts, lo)
        while i + len(want) <= len(self.tokens) and self.tokens[i][0] < hi:
            if [t[2] for t in self.tokens[i : i + len(want)]] == want:
                return self.tokens[i][0], self.tokens[i + len(want) - 1][1]
            i += 1
        return None

    def line_of(self, offset: int) -> int:
        return bisect.bisect_right(self.line_starts, offset)


def _skipped_nodes(tree: ast.Module) -> set[int]:
    """ids of nodes never mutated: docstrings, f-strings, annotations, imports, __all__."""
    skip: list[ast.AST] = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.JoinedStr, ast.Import, ast.ImportFrom)):
            skip.append(node)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            skip += [
                a.annotation
                for a in (
                    *node.args.args,
                    *node.args.kwonlyargs,
                    *node.args.posonlyargs,
                    node.args.vararg,
                    node.args.kwarg,
                )
                if a is not None and a.annotation
            ]
            skip += [node.returns] if node.returns else []
        elif isinstance(node, ast.AnnAssign):
            skip.append(node.annotation)
        elif isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            skip.append(node)
        elif (
            isinstance(node, ast.If)
            and isinstance(node.test, ast.Compare)
            and isinstance(node.test.left, ast.Name)
            and node.test.left.id == "__name__"
        ):
            skip.append(node)
        if (
            isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
            and node.body
            and isinstance(node.body[0], ast.Expr)
            and isinstance(node.body[0].value, ast.Constant)
        ):
            skip.append(node.body[0])
    return {id(n) for s in skip for n in ast.walk(s)}


def _number(value: int | float) -> str:
    if isinstance(value, int):
        return repr(value + 1)
    return repr(value * 2 if value else 1.0)


class _Finder(ast.NodeVisitor):
    """Collects (operator, start, end, replacement) for every mutable spot of a module."""

    def __init__(self, src: _Source, skip: set[int]):
        self.src, self.skip, self.found = src, skip, []

    def add(self, operator: str, span: tuple[int, int] | None, replacement: str) -> None:
        if span is not None:
            self.found.append((operator, span[0], span[1], replacement))

    def generic_visit(self, node: ast.AST) -> None:
        if id(node) in self.skip:
            return
        visit = getattr(self, "_" + type(node).__name__, None)
        if visit is not None:
            visit(node)
        super().generic_visit(node)

    def _between(self, left: ast.AST, right: ast.AST) -> tuple[int, int]:
        return self.src.span(left)[1], self.src.span(right)[0]

    def _Compare(self, node: ast.Compare) -> None:
        operands = [node.left, *node.comparators]
        for i, op in enumerate(node.ops):
            self.add(
                "compare",
                self.src.find(COMPARE_TOKENS[type(op)], *self._between(operands[i], operands[i + 1])),
                COMPARE[type(op)],
            )
        for operand in operands:
            if isinstance(operand, ast.Constant) and isinstance(operand.value, str):
                self.add("string", self.src.span(operand), repr("XX" + operand.value + "XX"))

    def _BinOp(self, node: ast.BinOp) -> None:
        if type(node.op) in BINOP:
            token, new = BINOP[type(node.op)]
            self.add("binop", self.src.find(token, *self._between(node.left, node.right)), new)

    def _AugAssign(self, node: ast.AugAssign) -> None:
        if type(node.op) in BINOP:
            token, new = BINOP[type(node.op)]
            self.add("binop", self.src.find(token + "=", *self._between(node.target, node.value)), new + "=")

    def _BoolOp(self, node: ast.BoolOp) -> None:
        token, new = BOOLOP[type(node.op)]
        for left, right in zip(node.values, node.values[1:]):
            self.add("boolop", self.src.find(token, *self._between(left, right)), new)

    def _UnaryOp(self, node: ast.UnaryOp) -> None:
        token = {ast.Not: "not", ast.USub: "-"}.get(type(node.op))
        if token:
            start, operand = self.src.span(node)[0], self.src.span(node.operand)[0]
            span = self.src.find(token, start, operand)
            if span is not None:
                end = span[1] + (
                    len(self.src.text[span[1] : operand]) - len(self.src.text[span[1] : operand].lstrip(" "))
                )
                self.add("unary", (span[0], end), "")

    def _Constant(self, node: ast.Constant) -> None:
        if isinstance(node.value, bool):
            self.add("bool", self.src.span(node), repr(not node.value))
        elif isinstance(node.value, (int, float)):
            self.add("number", self.src.span(node), _number(node.value))

    def _Call(self, node: ast.Call) -> None:
        func = node.func
        if isinstance(func, ast.Name) and func.id in CALLS:
            if func.id in ("int", "round") and not (len(node.args) == 1 and isinstance(node.args[0], ast.BinOp)):
                return  # int(len(x)) -> round(len(x)) changes nothing: only a computed number
            self.add("call", self.src.span(func), CALLS[func.id])
        elif isinstance(func, ast.Attribute) and func.attr in METHODS:
            end = self.src.span(func)[1]
            self.add("call", (end - len(func.attr), end), METHODS[func.attr])

    def _Expr(self, node: ast.Expr) -> None:
        if isinstance(node.value, (ast.Call, ast.Await)):
            self.add("statement", self.src.span(node), "pass")

    def _Break(self, node: ast.Break) -> None:
        self.add("loop", self.src.span(node), "continue")

    def _Continue(self, node: ast.Continue) -> None:
        self.add("loop", self.src.span(node), "break")


def _statement_line(tree: ast.Module, src: _Source):
    """offset -> first line of the innermost statement that contains it."""
    spans = sorted((*src.span(n), n.lineno) for n in ast.walk(tree) if isinstance(n, ast.stmt))

    def find(offset: int) -> int:
        inner = [(start, line) for start, end, line in spans if start <= offset < end]
        return max(inner)[1] if inner else src.line_of(offset)

    return find


def _scope(tree: ast.Module, src: _Source):
    """offset -> the name of what holds it: the qualified name of the innermost function or
    class (decorators included: "Expert.act"), or of the names a module- or class-level
    statement assigns ("GAIN", "FOV_DEG,NEAR,FAR", "Task.pitch"), else "<module>"."""
    spans = []

    def visit(body: list[ast.stmt], prefix: str, constants: bool) -> None:
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                first = node.decorator_list[0] if node.decorator_list else node
                spans.append((src.span(first)[0], src.span(node)[1], prefix + node.name))
                visit(node.body, f"{prefix}{node.name}.", isinstance(node, ast.ClassDef))
            elif constants and isinstance(node, (ast.Assign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                names = [n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)]
                spans.append((*src.span(node), prefix + (",".join(names) or "<module>")))

    visit(tree.body, "", True)

    def find(offset: int) -> str:
        inner = [(start, name) for start, end, name in spans if start <= offset < end]
        return max(inner)[1] if inner else "<module>"

    return find


def mutants(path: str, text: str) -> list[Mutant]:
    """Every mutant of one file (path relative to the repository root), in source order.
    A mutant's place is its scope's name (`_scope`), its operator and its rank among that
    scope's mutants of that operator: editing a docstring or another function leaves it;
    editing its own function renumbers only that function's mutants of the operators edited."""
    tree = ast.parse(text)
    src = _Source(text)
    statement_line, scope = _statement_line(tree, src), _scope(tree, src)
    finder = _Finder(src, _skipped_nodes(tree))
    finder.visit(tree)
    original = ast.dump(tree)
    out, seen, ranks = [], set(), {}
    for operator, start, end, replacement in sorted(finder.found, key=lambda f: (f[1], f[0])):
        line = src.line_of(start)
        if (start, end, replacement) in seen or PRAGMA in src.lines[line - 1]:
            continue
        seen.add((start, end, replacement))
        mutant = Mutant(path, line, operator, start, end, replacement, statement_line(start), "")
        try:
            changed = ast.dump(ast.parse(mutant.apply(text))) != original
        except SyntaxError:
            continue
        if changed:
            key = (scope(start), operator)
            ranks[key] = ranks.get(key, -1) + 1
            out.append(replace(mutant, place=f"{key[0]}:{operator}:{ranks[key]}"))
    return out


def planted(path: str, text: str, old: str, new: str, name: str) -> Mutant:
    """A hand-written mutant: the one occurrence of `old` in the file becomes `new`."""
    start = text.find(old)
    if start < 0 or text.find(old, start + 1) >= 0:
        raise ValueError(f"{path}: {old!r} must occur exactly once (planted mutant {name!r})")
    src = _Source(text)
    statement_line = _statement_line(ast.parse(text), src)(start)
    return Mutant(path, src.line_of(start), name, start, start + len(old), new, statement_line, f"planted:{name}")
