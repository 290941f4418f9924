"""leaderboard.html: a self-contained page (inline CSS and script, plots as base64 PNG) with the report's tables
and plots.

Tables sort by a click on a column's header (again: the other way round). Texts written in Markdown (the tables'
explanations, the footnote, the suite's description) show their inline code, bold and links; the cells of the
pairwise-wins table are coloured by their verdict (win, loss, undecided). Plots: the headline scores with their 95%
CIs (overall, transient, tracking; log scale), the mean error function over time per task (log scale) and IQM IAE
bars with their 95% bootstrap CI per task, drawn with matplotlib's object API (no pyplot, so no global backend
state); every entrant has its own colour and line style (:func:`entrant_styles`).
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from jinja2 import Environment
from markdown_it import MarkdownIt
from markupsafe import Markup

from quad_env.benchmark.scores import HEADLINES, privileged_names
from quad_env.benchmark.tables import WIN_MARKS, footnote, reduced_note, tables

__all__ = ["entrant_styles", "inline_markdown", "render_html"]

_INLINE = MarkdownIt("zero").enable(["backticks", "emphasis", "link"])
"""markdown-it-py with inline code, emphasis and links only; raw HTML is escaped, and links to other schemes than
http, https, mailto or a relative path (``javascript:``) stay text (markdown-it's ``validateLink``)."""


def inline_markdown(text: str) -> Markup:
    """HTML of a text with inline Markdown (```code```, ``**bold**``, ``*emphasis*``, ``[links](url)``); everything
    else is escaped, nothing inside code spans is interpreted."""
    return Markup(_INLINE.renderInline(text))


def entrant_styles(names: Sequence[str], privileged: Sequence[str] = ()) -> dict[str, tuple[Any, str]]:
    """``{name: (colour, line style)}``, distinct for every entrant: matplotlib's tab10, the light half of tab20,
    tab20b and tab20c (60 colours), then the same colours again with other line styles; privileged entrants are
    dashed."""
    from matplotlib import colormaps

    palette = [*colormaps["tab10"].colors, *colormaps["tab20"].colors[1::2]]
    palette += [*colormaps["tab20b"].colors, *colormaps["tab20c"].colors]
    styles = ("-", "-.", ":", (0, (5, 1, 1, 1, 1, 1)))
    return {
        n: (palette[i % len(palette)], "--" if n in privileged else styles[i // len(palette) % len(styles)])
        for i, n in enumerate(names)
    }


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _score_plot(doc: Mapping[str, Any], names: Sequence[str], styles: Mapping[str, tuple[Any, str]]) -> str | None:
    """The headline scores with their CIs, one panel each, entrants top-down in ranking order (None: no scores)."""
    from matplotlib.figure import Figure

    scores = doc["scores"]
    if not any(scores[n][h] is not None for n in names for h in HEADLINES):
        return None
    fig = Figure(figsize=(13.0, 1.2 + 0.32 * len(names)), layout="constrained")
    axes = fig.subplots(1, len(HEADLINES), sharey=True, squeeze=False).ravel()
    y = np.arange(len(names))
    for ax, head in zip(axes, HEADLINES, strict=True):
        for i, n in enumerate(names):
            value, ci = scores[n][head], scores[n].get(f"{head}_ci")
            if value is None:
                continue
            err = [[value - ci[0]], [ci[1] - value]] if ci else None
            color = styles[n][0]
            marker = "D" if doc["entrants"][n].get("privileged") else "o"
            ax.errorbar([value], [i], xerr=err, fmt=marker, color=color, ecolor=color, capsize=3, ms=5)
        ax.axvline(1.0, color="0.4", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_title(f"{head} (ratio to {doc['reference']})", fontsize=10)
        ax.tick_params(labelsize=8)
        ax.grid(True, axis="x", which="major", alpha=0.3)
    axes[0].set_yticks(y, names, fontsize=8)
    axes[0].set_ylim(len(names) - 0.5, -0.5)  # the best on top
    return _png(fig)


def _plots(doc: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(caption, base64 PNG): the headline scores with their CIs, mean error function over time per task (log y),
    IQM IAE bars with CI whiskers."""
    from matplotlib.figure import Figure  # no pyplot: no global backend state

    tasks = [t["name"] for t in doc["tasks"]]
    names = [*doc["ranking"], *privileged_names(doc)]
    if not names:
        return []
    styles = entrant_styles(names, privileged_names(doc))
    ents = doc["entrants"]
    scores = _score_plot(doc, names, styles)
    cols = min(3, len(tasks))
    rows = math.ceil(len(tasks) / cols)

    fig = Figure(figsize=(4.4 * cols, 3.0 * rows + 0.8), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, t in zip(axes, tasks, strict=False):
        for n in names:
            res = ents[n]["tasks"][t]
            if res.get("mean_error") is None:  # (the oracle's, on a reduced run)
                continue
            curve = np.maximum(np.asarray(res["mean_error"], dtype=float), 1e-12)
            time_s = res["dt"] * np.arange(1, len(curve) + 1)
            color, style = styles[n]
            ax.semilogy(time_s, curve, linestyle=style, color=color, lw=1.2, label=n)
        ax.set_title(t, fontsize=10)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.set_ylabel("mean e(R_d, R)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, which="major", alpha=0.3)
    for ax in axes[len(tasks) :]:
        ax.set_axis_off()
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(names), 6), fontsize=8)
    curves = _png(fig)

    fig = Figure(figsize=(4.4 * cols, 3.4 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    x = np.arange(len(names))
    for ax, t in zip(axes, tasks, strict=False):
        aggs = [ents[n]["tasks"][t]["aggregate"] for n in names]
        iqm = np.array([a["iae_iqm"] for a in aggs])
        lo = np.array([a["iae_iqm_ci"][0] for a in aggs])
        hi = np.array([a["iae_iqm_ci"][1] for a in aggs])
        err = np.vstack([np.maximum(iqm - lo, 0.0), np.maximum(hi - iqm, 0.0)])
        hatch = ["//" if ents[n].get("privileged") else "" for n in names]
        ax.bar(x, iqm, color=[styles[n][0] for n in names], yerr=err, capsize=3, ecolor="black", log=True, hatch=hatch)
        ax.set_xticks(x, names, rotation=60, ha="right", fontsize=7)
        ax.set_title(t, fontsize=10)
        ax.set_ylabel("IQM IAE (s)", fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(True, axis="y", alpha=0.3)
    for ax in axes[len(tasks) :]:
        ax.set_axis_off()
    bars = _png(fig)
    plots = [
        (
            "Error function over time: mean over episodes (a failed episode counts e = 2 after its end); dashed: "
            "privileged.",
            curves,
        ),
        ("IQM IAE per task with 95% bootstrap CI whiskers (log scale); hatched: privileged.", bars),
    ]
    if scores is not None:
        caption = (
            f"Overall, transient and tracking scores (paired ratios to {doc['reference']}, log scale; the dashed line "
            "is 1, left of it is better) with their 95% stratified bootstrap CIs; diamonds: privileged."
        )
        plots.insert(0, (caption, scores))
    return plots


_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 1500px;
       padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin-top: 1.8em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: right; white-space: nowrap; }
th { background: #f0f0f0; } td:first-child, th:first-child, .name { text-align: left; }
tr:nth-child(even) td { background: #fafafa; }
.note { background: #fff4d6; border-left: 4px solid #e0a800; padding: 0.5em 1em; }
.explain, footer { color: #555; font-size: 0.9em; } .scroll { overflow-x: auto; }
td.win { background: #d9f2dc !important; color: #14532d; } td.loss { background: #f9dcdc !important; color: #7f1d1d; }
td.tie { color: #666; }
img { max-width: 100%; } code { background: #f3f3f3; padding: 0 0.2em; }
th { cursor: pointer; user-select: none; } th:hover { background: #e2e2e2; }
th[aria-sort=ascending]::after { content: " \\25B2"; } th[aria-sort=descending]::after { content: " \\25BC"; }
"""

# Sorts a table by the column whose header is clicked (or focused and Enter): numbers (the leading number of a
# cell, "0.0021 [0.0009, 0.0031]", or the one after a verdict's mark, "▲ 0.91 (3/0)") by value, other text
# alphabetically, empty cells ("—") last either way.
_SCRIPT = """
function sortKey(cell) {
  var text = cell.textContent.trim(), value = parseFloat(text.replace(/^[\\u25B2\\u25BC\\u00B7] /, ""));
  return isNaN(value) ? text : value;
}
function compareKeys(a, b) {
  var na = typeof a === "number", nb = typeof b === "number";
  if (na && nb) { return a - b; }
  if (na !== nb) { return na ? -1 : 1; }
  return a.localeCompare(b);
}
document.querySelectorAll("table.sortable").forEach(function (table) {
  var heads = Array.prototype.slice.call(table.tHead.rows[0].cells);
  heads.forEach(function (th, col) {
    function sort() {
      var ascending = th.getAttribute("aria-sort") !== "ascending";
      heads.forEach(function (h) { h.removeAttribute("aria-sort"); });
      th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
      var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
      rows.sort(function (r, s) {
        var a = sortKey(r.cells[col]), b = sortKey(s.cells[col]);
        if ((a === "—") !== (b === "—")) { return a === "—" ? 1 : -1; }
        return ascending ? compareKeys(a, b) : compareKeys(b, a);
      });
      rows.forEach(function (r) { body.appendChild(r); });
    }
    th.tabIndex = 0;
    th.title = "sort by this column";
    th.addEventListener("click", sort);
    th.addEventListener("keydown", function (e) {
      if (e.key === "Enter" || e.key === " ") { e.preventDefault(); sort(); }
    });
  });
});
"""


_VERDICT_CLASSES = {WIN_MARKS[-1]: "win", WIN_MARKS[1]: "loss", WIN_MARKS[0]: "tie"}


def _verdict_class(cell: str) -> Markup | str:
    """The class attribute of a pairwise-wins cell by its mark (``▲ 0.91 (3/0)``: win), else nothing."""
    cls = _VERDICT_CLASSES.get(cell[:1]) if cell[1:2] == " " else None
    return Markup(' class="{}"').format(cls) if cls else ""


_PAGE = Environment(autoescape=True, trim_blocks=True, lstrip_blocks=True).from_string(
    """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>{{ title }}</title><style>{{ css }}</style></head><body>
<h1>{{ title }}</h1>
{% if description %}<p>{{ description }}</p>
{% endif %}
{% if reduced %}<p class="note">{{ reduced }}</p>
{% endif %}
{% for t in tables %}
<h2>{{ t.title }}</h2><p class="explain">{{ t.explain }}</p>
<div class="scroll"><table class="sortable"><thead><tr>
{%- for h in t.header %}<th{{ t.classes[loop.index0] }}>{{ h }}</th>{% endfor %}</tr></thead>
<tbody>
{% for row in t.rows %}
<tr>{% for c, cls in row %}<td{{ cls }}>{{ c }}</td>{% endfor %}</tr>
{% endfor %}
</tbody></table></div>
{% endfor %}
{% if plots %}<h2>Plots</h2>
{% endif %}
{% for caption, png in plots %}
<figure><img alt="{{ caption }}" src="data:image/png;base64,{{ png }}">
<figcaption class="explain">{{ caption }}</figcaption></figure>
{% endfor %}
<footer><ol>{% for line in notes %}<li>{{ line }}</li>{% endfor %}</ol></footer>
<script>{{ script }}</script></body></html>
"""
)
"""The page's template (Jinja2, every value escaped unless it is Markup: the texts rendered from Markdown)."""


def render_html(doc: Mapping[str, Any]) -> str:
    """leaderboard.html: self-contained (inline CSS and script, plots as base64 PNG)."""
    s = doc["suite"]
    rendered = []
    for title, explain, header, rows in tables(doc):
        name = [Markup(' class="name"') if h == "entrant" else "" for h in header]  # left-aligned, as the first
        cells = [[(c, a or _verdict_class(c)) for a, c in zip(name, row, strict=True)] for row in rows]
        rendered.append(
            {"title": title, "explain": inline_markdown(explain), "header": header, "classes": name, "rows": cells}
        )
    return _PAGE.render(
        title=f"Leaderboard: {s['name']}, version {s['version']}",
        css=Markup(_CSS),
        script=Markup(_SCRIPT),
        description=inline_markdown(s["description"]) if s.get("description") else None,
        reduced=inline_markdown(reduced_note(doc)) if doc["settings"]["reduced"] else None,
        tables=rendered,
        plots=_plots(doc),
        notes=[inline_markdown(line) for line in footnote(doc)],
    )
