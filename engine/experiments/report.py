"""The experiment report: report/index.html (Jinja2, autoescaped), report/results.json and
matplotlib plots (PNG): coverage and quality against each swept setting, and the distance
matrix of one run with its chosen transitions marked (as in Kovar et al. 2002's figures).
Imported only when a report is written: matplotlib and Jinja2 stay out of the engine's core.
"""

# ruff: noqa: E501  (the HTML template's lines)
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

MATRIX_FRAMES = 1200  # the distance-matrix picture shows at most this many frames a side


def results_json(result: dict) -> dict:
    """The JSON-safe part of an experiment's result (no database)."""
    return {k: v for k, v in result.items() if k != "database"}


def _label(changes: dict) -> str:
    return ", ".join(f"{k}={_fmt(v)}" for k, v in changes.items()) or "defaults"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _series(result: dict, key: str):
    """For one swept key: [(label of the other settings, [x], [run])], x in sweep order."""
    others = [k for k in result["sweeps"] if k != key]
    groups: dict[tuple, list] = {}
    for r in result["runs"]:
        tag = tuple((k, r["changes"].get(k)) for k in others)
        groups.setdefault(tag, []).append(r)
    out = []
    order = result["sweeps"][key]
    for tag, runs in groups.items():
        runs = sorted(runs, key=lambda r: order.index(r["changes"][key]))
        out.append((_label(dict(tag)), [r["changes"][key] for r in runs], runs))
    return out


def _plot_key(plt, result: dict, key: str, out: Path) -> list[str]:
    values = result["sweeps"][key]
    numeric = _numeric(values)
    xs_all = list(values)
    pos = (lambda x: x) if numeric else (lambda x: xs_all.index(x))
    series = _series(result, key)
    files = []
    # coverage
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=100)
    sources = sorted(result["runs"][0]["sources"]) if result["runs"] else []
    if len(series) == 1:
        label, xs, runs = series[0]
        for s in sources:
            ax.plot([pos(x) for x in xs], [r["sources"][s]["share_in_graph"] for r in runs], marker="o", label=s)
    else:
        for label, xs, runs in series:
            ax.plot(
                [pos(x) for x in xs],
                [r["min_source_share_in_graph"] for r in runs],
                marker="o",
                label=f"least source; {label}",
            )
    ax.axhline(0.8, color="grey", lw=0.8, ls="--")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(key)
    ax.set_ylabel("share of frames in the graph")
    ax.set_title(f"coverage against {key}")
    if not numeric:
        ax.set_xticks(range(len(xs_all)), [str(x) for x in xs_all])
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    name = f"coverage_{key}.png"
    fig.savefig(out / name)
    plt.close(fig)
    files.append(name)
    # quality
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=100)
    for label, xs, runs in series:
        suffix = "" if len(series) == 1 else f"; {label}"
        ax.plot(
            [pos(x) for x in xs],
            [r["cut_p99_over_natural_p99"] or np.nan for r in runs],
            marker="o",
            label=f"cut jump p99 / natural p99{suffix}",
        )
        ax.plot(
            [pos(x) for x in xs],
            [r["skating_over_source"] or np.nan for r in runs],
            marker="s",
            ls=":",
            label=f"planted-foot speed / source's{suffix}",
        )
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.axhline(1.2, color="grey", lw=0.8, ls=":")
    ax.set_xlabel(key)
    ax.set_ylabel("ratio (lower is better)")
    ax.set_title(f"quality against {key}")
    if not numeric:
        ax.set_xticks(range(len(xs_all)), [str(x) for x in xs_all])
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    name = f"quality_{key}.png"
    fig.savefig(out / name)
    plt.close(fig)
    files.append(name)
    return files


def distance_matrix(db, max_frames: int = MATRIX_FRAMES):
    """(frames shown, D matrix float32, jumps as (row, col) in the shown frames' indices).
    D(i, j) = S(i + 1, j); with more than max_frames frames every k-th frame is shown."""
    F = db.num_frames
    step = max(1, int(np.ceil(F / max_frames)))
    rows = np.arange(0, max(F - 1, 0), step)
    X = np.asarray(db.features, dtype=np.float64)
    a, b = X[rows + 1], X[rows]
    D = np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T, 0.0)
    g = db.graph
    return rows, D.astype(np.float32), (g.src // step, g.dst // step)


def _plot_matrix(plt, db, sources, out: Path) -> str:
    rows, D, (ji, jj) = distance_matrix(db)
    fig, ax = plt.subplots(figsize=(6.4, 6.4), dpi=100)
    ax.imshow(np.sqrt(D), cmap="viridis", interpolation="nearest", origin="upper")
    ok = (ji < len(rows)) & (jj < len(rows))
    ax.scatter(jj[ok], ji[ok], s=5, c="red", marker="o", linewidths=0, alpha=0.8, label="transitions kept")
    step = rows[1] - rows[0] if len(rows) > 1 else 1
    last = None
    for c in range(db.num_clips):
        edge = db.starts[c] / step
        ax.axhline(edge - 0.5, color="white", lw=0.3)
        ax.axvline(edge - 0.5, color="white", lw=0.3)
        if sources[c] != last and c:
            ax.axhline(edge - 0.5, color="orange", lw=1.0)
            ax.axvline(edge - 0.5, color="orange", lw=1.0)
        last = sources[c]
    ax.set_xlabel("to frame j")
    ax.set_ylabel("from frame i")
    ax.set_title("D(i, j): dark is close; red: transitions; orange: sources", fontsize=10)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    name = "distance_matrix.png"
    fig.savefig(out / name)
    plt.close(fig)
    return name


_TEMPLATE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>avatar experiment</title>
<style>body{font-family:sans-serif;margin:2em;max-width:80em}table{border-collapse:collapse;font-size:90%}
td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}th{background:#eee}td.l,th.l{text-align:left}
.bad{color:#b00}</style></head><body>
<h1>avatar experiment</h1>
<p>{{ clips|length }} clips from {{ sources|length }} sources ({{ sources|join(", ") }}); {{ runs|length }} settings.
Swept: {% for k, v in sweeps.items() %}<b>{{ k }}</b> = {{ v|join(", ") }}{% if not loop.last %}; {% endif %}{% endfor %}.</p>
<h2>What the columns mean</h2>
<ul>
<li><b>in graph</b>: frames a walk can enter (the largest strongly connected component, or frames that reach a cycle).</li>
<li><b>least source</b>: the source with the smallest share of its frames in the graph.</li>
<li><b>cut / natural</b>: the 99th percentile of the joint-velocity jump at a blended cut in a random walk, over that of the
source clips' own frame-to-frame changes; at most 1 means the cuts are as smooth as the captured motion.</li>
<li><b>feet / source</b>: mean speed of a planted foot in the walk over that in the source clips (foot skating).</li>
<li><b>visits all</b>: a {{ visit_frames }}-frame random walk shows frames of every source.</li>
</ul>
<h2>Results</h2>
<table><tr><th class="l">settings</th><th>transitions</th><th>between clips</th><th>between sources</th><th>in graph</th>
<th>least source</th><th>cut / natural</th><th>feet / source</th><th>visits all</th><th>build s</th></tr>
{% for r in runs %}<tr><td class="l">{{ r.label }}</td><td>{{ r.transitions }}</td><td>{{ r.cross_clip_transitions }}</td>
<td>{{ r.cross_source_transitions }}</td><td>{{ r.frames_in_graph }} / {{ r.frames }}</td>
<td{% if r.min_source_share_in_graph < 0.8 %} class="bad"{% endif %}>{{ r.least }} {{ "%.0f"|format(100 * r.min_source_share_in_graph) }}%</td>
<td>{{ r.cut }}</td><td>{{ r.feet }}</td><td>{{ "yes" if r.walk_visits_every_source else "no" }}</td><td>{{ "%.2f"|format(r.build_seconds) }}</td></tr>
{% endfor %}</table>
<h2>Frames in the graph per source</h2>
<table><tr><th class="l">settings</th>{% for s in sources %}<th>{{ s }}</th>{% endfor %}</tr>
{% for r in runs %}<tr><td class="l">{{ r.label }}</td>{% for s in sources %}{% set x = r.sources[s] %}
<td{% if x.share_in_graph < 0.8 %} class="bad"{% endif %}>{{ x.frames_in_graph }} / {{ x.frames }} ({{ x.cross_source_transitions }} to others)</td>{% endfor %}</tr>
{% endfor %}</table>
{% for img in plots %}<p><img src="{{ img }}" alt="{{ img }}"></p>{% endfor %}
{% if matrix %}<h2>Distance matrix</h2><p>Run: {{ matrix_label }}.</p><p><img src="{{ matrix }}" alt="distance matrix"></p>{% endif %}
<h2>Clips</h2><ul>{% for c in clips %}<li>{{ c }}</li>{% endfor %}</ul>
{% if left_out %}<h2>Left out</h2><ul>{% for name, why in left_out %}<li>{{ name }}: {{ why }}</li>{% endfor %}</ul>{% endif %}
<p>All figures are in results.json.</p>
</body></html>
"""


def write_report(result: dict, out_dir, visit_frames: int = 5000) -> Path:
    """Write index.html, results.json and the plots into out_dir (created); returns index.html."""
    import jinja2
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = results_json(result)
    tmp = out / f".results.json.tmp{os.getpid()}"
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, out / "results.json")
    plots = []
    for key in result["sweeps"]:
        plots += _plot_key(plt, result, key, out)
    matrix = None
    if result.get("database") is not None:
        db, sources = result["database"]
        if db.num_frames > 1:
            matrix = _plot_matrix(plt, db, sources, out)
    runs = []
    for r in result["runs"]:
        runs.append(
            {
                **r,
                "label": _label(r["changes"]),
                "least": min(r["sources"], key=lambda k: r["sources"][k]["share_in_graph"]) if r["sources"] else "-",
                "cut": "-" if r["cut_p99_over_natural_p99"] is None else f"{r['cut_p99_over_natural_p99']:.2f}",
                "feet": "-" if r["skating_over_source"] is None else f"{r['skating_over_source']:.2f}",
            }
        )
    sources = sorted(result["runs"][0]["sources"]) if result["runs"] else []
    env = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined)
    kept = result.get("kept_run")
    html = env.from_string(_TEMPLATE).render(
        clips=result["clips"],
        left_out=result.get("left_out", []),
        sources=sources,
        runs=runs,
        sweeps=result["sweeps"],
        plots=plots,
        matrix=matrix,
        matrix_label=_label(result["runs"][kept]["changes"]) if matrix and kept is not None else "",
        visit_frames=visit_frames,
    )
    tmp = out / f".index.html.tmp{os.getpid()}"
    tmp.write_text(html)
    os.replace(tmp, out / "index.html")
    return out / "index.html"
