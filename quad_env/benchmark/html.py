"""leaderboard.html: a self-contained page (inline CSS, plots as base64 PNG) with the report's tables and plots.

Plots: the mean error function over time per task (log scale) and IQM IAE bars with their 95% bootstrap CI per
task, drawn with matplotlib's object API (no pyplot, so no global backend state).
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from quad_env.benchmark.scores import privileged_names
from quad_env.benchmark.tables import footnote, reduced_note, tables

__all__ = ["render_html"]


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _plots(doc: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(caption, base64 PNG): mean error function over time per task (log y), IQM IAE bars with CI whiskers."""
    from matplotlib import colormaps
    from matplotlib.figure import Figure  # no pyplot: no global backend state

    tasks = [t["name"] for t in doc["tasks"]]
    names = [*doc["ranking"], *privileged_names(doc)]
    if not names:
        return []
    cmap = colormaps["tab10" if len(names) <= 10 else "tab20"]
    colors = {n: cmap(i % cmap.N) for i, n in enumerate(names)}
    ents = doc["entrants"]
    cols = min(3, len(tasks))
    rows = math.ceil(len(tasks) / cols)

    fig = Figure(figsize=(4.4 * cols, 3.0 * rows + 0.8), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, t in zip(axes, tasks, strict=False):
        for n in names:
            res = ents[n]["tasks"][t]
            curve = np.maximum(np.asarray(res["mean_error"], dtype=float), 1e-12)
            time_s = res["dt"] * np.arange(1, len(curve) + 1)
            style = "--" if ents[n].get("privileged") else "-"
            ax.semilogy(time_s, curve, style, color=colors[n], lw=1.2, label=n)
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
        ax.bar(x, iqm, color=[colors[n] for n in names], yerr=err, capsize=3, ecolor="black", log=True, hatch=hatch)
        ax.set_xticks(x, names, rotation=60, ha="right", fontsize=7)
        ax.set_title(t, fontsize=10)
        ax.set_ylabel("IQM IAE (s)", fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(True, axis="y", alpha=0.3)
    for ax in axes[len(tasks) :]:
        ax.set_axis_off()
    bars = _png(fig)
    return [
        (
            "Error function over time: mean over episodes (a failed episode counts e = 2 after its end); dashed: "
            "privileged.",
            curves,
        ),
        ("IQM IAE per task with 95% bootstrap CI whiskers (log scale); hatched: privileged.", bars),
    ]


_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 1500px;
       padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin-top: 1.8em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: right; white-space: nowrap; }
th { background: #f0f0f0; } td:first-child, th:first-child { text-align: left; }
tr:nth-child(even) td { background: #fafafa; }
.note { background: #fff4d6; border-left: 4px solid #e0a800; padding: 0.5em 1em; }
.explain, footer { color: #555; font-size: 0.9em; } .scroll { overflow-x: auto; }
img { max-width: 100%; } code { background: #f3f3f3; padding: 0 0.2em; }
"""


def render_html(doc: Mapping[str, Any]) -> str:
    """leaderboard.html: self-contained (inline CSS, plots as base64 PNG)."""
    s = doc["suite"]
    esc = html.escape
    title = f"Leaderboard: {s['name']}, version {s['version']}"
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{esc(title)}</h1>",
    ]
    if s.get("description"):
        parts.append(f"<p>{esc(s['description'])}</p>")
    if doc["settings"]["reduced"]:
        parts.append(f'<p class="note">{esc(reduced_note(doc))}</p>')
    for table_title, explain, header, rows in tables(doc):
        parts.append(f'<h2>{esc(table_title)}</h2><p class="explain">{esc(explain)}</p>')
        parts.append('<div class="scroll"><table><thead><tr>')
        parts.append("".join(f"<th>{esc(h)}</th>" for h in header) + "</tr></thead><tbody>")
        parts += ["<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>" for row in rows]
        parts.append("</tbody></table></div>")
    plots = _plots(doc)
    if plots:
        parts.append("<h2>Plots</h2>")
    for caption, png in plots:
        parts.append(f'<figure><img alt="{esc(caption)}" src="data:image/png;base64,{png}">')
        parts.append(f'<figcaption class="explain">{esc(caption)}</figcaption></figure>')
    parts.append("<footer><ol>" + "".join(f"<li>{esc(line)}</li>" for line in footnote(doc)) + "</ol></footer>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
