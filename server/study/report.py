"""The paper's study figures as PNG and the matching summary table.

- ``tlx.png``: NASA-TLX per subscale, weighted and normalised to [0, 100] (wᵢ·rᵢ / 5), plus the
  overall weighted and raw workload, mean ± sample standard deviation per method.
- ``demos.png``: demo smoothness (LDLJ), bracket-position spread before insertion [cm] and demo
  duration [s], per-participant values with mean ± sd per method.
- ``summary.json`` / ``summary.md``: the numbers behind the figures with the Wilcoxon test.

Figures use ``matplotlib.figure.Figure`` directly (Agg canvas, no pyplot state, thread-safe).
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from server.study import tlx
from server.study.analysis import METHODS, participant_condition_table, per_participant, summary
from server.study.store import StudyStore

FigureName = Literal["tlx", "demos"]
FIGURES: tuple[FigureName, ...] = ("tlx", "demos")
COLORS = {"kinesthetic": "tab:blue", "space_mouse": "tab:red"}  # as in the paper
LABELS = {"kinesthetic": "Kinesthetic", "space_mouse": "Space-Mouse"}
# metric -> (title, unit, display scale)
ROWS: dict[str, tuple[str, str, float]] = {
    "weighted": ("TLX weighted workload", "0–100", 1.0),
    "raw": ("Raw TLX", "0–100", 1.0),
    **{f"adjusted_{s}": (f"TLX {tlx.TITLES[s]} (weighted)", "0–100", 1.0) for s in tlx.SUBSCALES},
    "ldlj": ("Smoothness (LDLJ, higher is smoother)", "", 1.0),
    "pre_insertion_spread_m": ("Bracket spread before insertion", "cm", 100.0),
    "duration_s": ("Demonstration duration", "s", 1.0),
}


def table_rows(summ: dict[str, Any]) -> list[dict[str, Any]]:
    """Display rows (metric, title, unit, per-method mean/sd, n, W, p) in display units."""
    out = []
    for metric, (title, unit, k) in ROWS.items():
        m = summ["metrics"][metric]

        def scaled(v: float | None, k: float = k) -> float | None:
            return None if v is None else v * k

        out.append(
            {
                "metric": metric,
                "title": title,
                "unit": unit,
                **{f"mean_{x}": scaled(m["mean"][x]) for x in METHODS},
                **{f"sd_{x}": scaled(m["std"][x]) for x in METHODS},
                **{f"n_{x}": m["n"][x] for x in METHODS},
                "n_pairs": m["n_pairs"],
                "wilcoxon_w": m["statistic"],
                "p_value": m["p_value"],
            }
        )
    return out


def _fmt(v: float | None, digits: int = 2) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


def markdown_table(summ: dict[str, Any]) -> str:
    """The summary as a Markdown table (one line per metric)."""
    head = (
        f"Study {summ['study']['name']!r}: {summ['n_participants']} participants.\n\n"
        "| metric | Space-Mouse mean ± sd | Kinesthetic mean ± sd | pairs | W | p |\n"
        "| --- | --- | --- | --- | --- | --- |\n"
    )
    lines = []
    for r in table_rows(summ):
        unit = f" [{r['unit']}]" if r["unit"] else ""
        lines.append(
            f"| {r['title']}{unit} | {_fmt(r['mean_space_mouse'])} ± {_fmt(r['sd_space_mouse'])} "
            f"| {_fmt(r['mean_kinesthetic'])} ± {_fmt(r['sd_kinesthetic'])} | {r['n_pairs']} "
            f"| {_fmt(r['wilcoxon_w'], 1)} | {_fmt(r['p_value'], 4)} |"
        )
    return head + "\n".join(lines) + "\n"


def _bar_ax(ax: Axes, labels: list[str], summ: dict[str, Any], metrics: list[str]) -> None:
    x = np.arange(len(metrics))
    width = 0.38
    for i, method in enumerate(("kinesthetic", "space_mouse")):
        means = [summ["metrics"][m]["mean"][method] for m in metrics]
        sds = [summ["metrics"][m]["std"][method] for m in metrics]
        means = [math.nan if v is None else v for v in means]
        sds = [0.0 if v is None else v for v in sds]
        ax.bar(
            x + (i - 0.5) * width,
            means,
            width,
            yerr=sds,
            capsize=3,
            color=COLORS[method],
            label=f"{LABELS[method]} (n={summ['metrics'][metrics[0]]['n'][method]})",
        )
    ax.set_xticks(x, labels, rotation=20, ha="right")
    ax.set_ylim(0, 100)
    ax.grid(axis="y", alpha=0.3)


def tlx_figure(summ: dict[str, Any]) -> Figure:
    """Bar chart of the weighted, normalised TLX subscales and overall workload per method."""
    fig = Figure(figsize=(9, 4.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    metrics = [f"adjusted_{s}" for s in tlx.SUBSCALES] + ["weighted", "raw"]
    labels = [tlx.TITLES[s] for s in tlx.SUBSCALES] + ["Weighted TLX", "Raw TLX"]
    _bar_ax(ax, labels, summ, metrics)
    ax.set_ylabel("workload (weighted, normalised to [0, 100])")
    ax.set_title(
        f"NASA-TLX, {summ['n_participants']} participants: weighted "
        f"{_fmt(summ['metrics']['weighted']['mean']['space_mouse'])} (Space-Mouse) vs "
        f"{_fmt(summ['metrics']['weighted']['mean']['kinesthetic'])} (kinesthetic), "
        f"p = {_fmt(summ['metrics']['weighted']['p_value'], 4)}"
    )
    ax.legend(loc="upper left")
    fig.tight_layout()
    return fig


def demos_figure(summ: dict[str, Any], table: list[dict[str, Any]]) -> Figure:
    """Three panels: smoothness, spread before insertion [cm], duration [s] per method."""
    fig = Figure(figsize=(10, 4), dpi=100)
    FigureCanvasAgg(fig)
    for k, metric in enumerate(("ldlj", "pre_insertion_spread_m", "duration_s")):
        ax = fig.add_subplot(1, 3, k + 1)
        title, unit, scale = ROWS[metric]
        values = per_participant(table, metric)
        for i, method in enumerate(("kinesthetic", "space_mouse")):
            ys = np.array(list(values[method].values())) * scale
            if ys.size:
                jitter = np.linspace(-0.08, 0.08, ys.size)
                ax.scatter(i + jitter, ys, color=COLORS[method], alpha=0.6, s=18)
                sd = float(np.std(ys, ddof=1)) if ys.size > 1 else 0.0
                ax.errorbar(i + 0.25, ys.mean(), yerr=sd, fmt="o", color="black", capsize=4)
        p = summ["metrics"][metric]["p_value"]
        ax.set_xticks([0, 1], [LABELS["kinesthetic"], LABELS["space_mouse"]])
        ax.set_xlim(-0.5, 1.6)
        ax.set_title(f"{title}\np = {_fmt(p, 4)}", fontsize=9)
        ax.set_ylabel(unit or "LDLJ")
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def render_png(store: StudyStore, study_id: int, name: FigureName) -> bytes:
    """One figure of the report as PNG bytes."""
    summ = summary(store, study_id)
    if name == "tlx":
        fig = tlx_figure(summ)
    else:
        fig = demos_figure(summ, participant_condition_table(store, study_id))
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def write_report(store: StudyStore, study_id: int, out_dir: Path) -> list[Path]:
    """Write ``tlx.png``, ``demos.png``, ``summary.json`` and ``summary.md``; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    summ = summary(store, study_id)
    paths = []
    for name in FIGURES:
        path = out_dir / f"{name}.png"
        path.write_bytes(render_png(store, study_id, name))
        paths.append(path)
    doc = summ | {"table": table_rows(summ)}
    (out_dir / "summary.json").write_text(json.dumps(doc, indent=2), encoding="utf-8")
    (out_dir / "summary.md").write_text(markdown_table(summ), encoding="utf-8")
    return [*paths, out_dir / "summary.json", out_dir / "summary.md"]
