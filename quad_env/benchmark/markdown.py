"""leaderboard.md: the report's tables as Markdown, then the footnote (suite version, seeds, command, machine)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from quad_env.benchmark.tables import footnote, reduced_note, tables

__all__ = ["markdown_table", "render_markdown"]


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """A Markdown table: the entrant column left-aligned, every other (numbers) right-aligned."""
    align = ["---" if h == "entrant" else "---:" for h in header]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(align) + " |"]
    return lines + ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows]


def render_markdown(doc: Mapping[str, Any]) -> str:
    """leaderboard.md: the tables, then a footnote with suite version, seeds, command and wall time."""
    s = doc["suite"]
    lines = [f"# Leaderboard: {s['name']}, version {s['version']}", ""]
    if s.get("description"):
        lines += [s["description"], ""]
    if doc["settings"]["reduced"]:
        lines += [f"> **{reduced_note(doc)}**", ""]
    for title, explain, header, rows in tables(doc):
        lines += [f"## {title}", "", explain, "", *markdown_table(header, rows), ""]
    lines += ["---", ""] + [f"{i + 1}. {line}" for i, line in enumerate(footnote(doc))]
    return "\n".join(lines) + "\n"
