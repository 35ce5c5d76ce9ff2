"""A small table model rendered to Markdown and LaTeX (booktabs).

A `Table` is a header and rows of `Cell`s plus notes printed under it. Numbers are already
formatted by the builder; rendering only decides bold, the ± part and escaping.
"""

from __future__ import annotations

from dataclasses import dataclass, field

EMPTY = "—"


@dataclass(frozen=True)
class Cell:
    """One table cell: `text` (e.g. "92.67"), optional `pm` ("2.49"), `bold`, `suffix` ("n=2", "a")."""

    text: str
    pm: str = ""
    bold: bool = False
    suffix: str = ""


@dataclass
class Table:
    title: str
    header: list[str]
    rows: list[list[Cell]]
    notes: list[str] = field(default_factory=list)


def _md_cell(cell: Cell) -> str:
    text = f"**{cell.text}**" if cell.bold else cell.text
    if cell.pm:
        text += f" ± {cell.pm}"
    return text + (f" <sup>{cell.suffix}</sup>" if cell.suffix else "")


def to_markdown(table: Table, title: bool = True) -> str:
    """GitHub Markdown: title (bold; left out where a heading already gives it), pipe table
    (first column left, others centred), notes."""
    lines = [f"**{table.title}**", ""] if title else []
    lines += [
        "| " + " | ".join(table.header) + " |",
        "|" + "|".join([":---"] + [":---:"] * (len(table.header) - 1)) + "|",
    ]
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in table.rows]
    if table.notes:
        lines += [""] + [f"{note}  " for note in table.notes]
    return "\n".join(lines) + "\n"


_TEX_ESCAPES = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\^{}",
    "—": "---",
    "±": r"$\pm$",
    "×": r"$\times$",
    "Δ": r"$\Delta$",
}


def tex_escape(text: str) -> str:
    """Escape LaTeX specials (and map —, ±, ×, Δ to their LaTeX forms)."""
    return "".join(_TEX_ESCAPES.get(ch, ch) for ch in text)


def _tex_cell(cell: Cell) -> str:
    text = tex_escape(cell.text)
    text = rf"\textbf{{{text}}}" if cell.bold else text
    if cell.pm:
        text += rf"{{\scriptsize$\pm${tex_escape(cell.pm)}}}"
    return text + (rf"$^{{\mathrm{{{tex_escape(cell.suffix)}}}}}$" if cell.suffix else "")


def to_latex(table: Table) -> str:
    """A booktabs `table` environment (needs \\usepackage{booktabs}); notes as a footnotesize block."""
    spec = "l" + "c" * (len(table.header) - 1)
    lines = [
        r"\begin{table}[t]",
        r"\centering",
        rf"\caption{{{tex_escape(table.title)}}}",
        rf"\begin{{tabular}}{{{spec}}}",
        r"\toprule",
        " & ".join(rf"\textbf{{{tex_escape(h)}}}" for h in table.header) + r" \\",
        r"\midrule",
    ]
    lines += [" & ".join(_tex_cell(c) for c in row) + r" \\" for row in table.rows]
    lines += [r"\bottomrule", r"\end{tabular}"]
    if table.notes:
        lines += [r"\par\smallskip\footnotesize"] + [tex_escape(n) + r"\par" for n in table.notes]
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"
