"""Text tables: aligned plain text for the terminal, GitHub Markdown for reports and the README."""

from __future__ import annotations

from typing import Any, List, Optional, Sequence


def text_table(rows: Sequence[Sequence[str]], indent: str = "  ", align: Optional[str] = None) -> List[str]:
    """One line per row, columns padded to their widest cell and two spaces apart, trailing
    blanks stripped; ``align`` has one 'l' (default) or 'r' per column."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    align = align or "l" * len(widths)
    return [indent + "  ".join(c.rjust(w) if a == "r" else c.ljust(w) for c, w, a in zip(r, widths, align)).rstrip()
            for r in rows]


def _md_cell(value: Any) -> str:
    text = str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]], align: Optional[str] = None) -> List[str]:
    """GitHub Markdown table lines; ``align`` has one 'l', 'r' or '-' (no alignment) per column,
    default: the first column left, the others right."""
    align = align or "l" + "r" * (len(header) - 1)
    sep = [{"l": ":---", "r": "---:"}.get(a, "---") for a in align]
    out = ["| " + " | ".join(_md_cell(h) for h in header) + " |", "|" + "|".join(sep) + "|"]
    out += ["| " + " | ".join(_md_cell(v) for v in row) + " |" for row in rows]
    return out
