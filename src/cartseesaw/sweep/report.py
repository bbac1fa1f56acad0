"""HTML reports of Monte-Carlo runs and sweeps: one self-contained file, figures inlined.

matplotlib is imported here, lazily, and only when a report is written.
"""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..signals import SIGNALS

HISTOGRAM_METRICS = (
    "iae_r",
    "settling_time_r",
    "overshoot_r",
    "steady_state_error_r",
    "peak_force",
    "max_abs_r",
    "max_abs_theta",
    "force_effort",
)
_UNITS = {
    "iae_r": ("m*s", 1.0),
    "ise_r": ("m^2*s", 1.0),
    "settling_time_r": ("s", 1.0),
    "overshoot_r": ("%", 1.0),
    "steady_state_error_r": ("mm", 1e3),
    "peak_force": ("N", 1.0),
    "max_abs_r": ("mm", 1e3),
    "max_abs_theta": ("deg", 180 / math.pi),
    "force_effort": ("N^2*s", 1.0),
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return html.escape(str(v))


def _table(rows: list[dict[str, Any]], columns: list[str]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{_fmt(r.get(c, ''))}</td>" for c in columns) + "</tr>" for r in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


_STYLE = (
    "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}"
    "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 8px;"
    "font-size:13px;text-align:right}code{font-size:12px}</style>"
)


def montecarlo_report(
    path: Path,
    summary: dict[str, Any],
    values: dict[str, np.ndarray],
    metrics: dict[str, np.ndarray],
) -> None:
    """Write the Monte-Carlo report: fractions, a histogram per metric, the worst cases."""
    plt = _pyplot()
    names = [m for m in HISTOGRAM_METRICS if m in metrics]
    cols = 4
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        unit, scale = _UNITS.get(name, ("", 1.0))
        v = metrics[name] * scale
        finite = v[np.isfinite(v)]
        if finite.size:
            ax.hist(finite, bins=min(50, max(5, int(np.sqrt(finite.size)))), color="#4477aa")
        off = v.size - finite.size
        ax.set_title(f"{name}" + (f" ({off} not finite)" if off else ""), fontsize=10)
        ax.set_xlabel(unit)
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    fig.tight_layout()
    hist = _png(fig)
    plt.close(fig)
    param_rows = [{"parameter": k, **v} for k, v in summary["parameters"].items()]
    metric_rows = [{"metric": k, **v} for k, v in summary["metrics"].items()]
    stat_cols = ["count", "mean", "std", "min", "p05", "median", "p95", "max", "n_inf", "n_nan"]
    worst_cols = ["index", "seed", "status", "settled", "within_stroke", "iae_r", "max_abs_r"]
    worst_rows = [{**w, **w["params"]} for w in summary["worst"]]
    pcols = list(values)
    text = f"""<!doctype html><html><head><meta charset="utf-8">
<title>cartseesaw Monte-Carlo</title>{_STYLE}</head><body>
<h1>Monte-Carlo: {html.escape(summary["controller"])}, N = {summary["n"]}</h1>
<p>Variations: {html.escape(", ".join(summary["variations"]) or "none")}; seed {
        summary["seed"]
    }.</p>
<p><b>{summary["fraction_ok"] * 100:.1f} %</b> ok (completed, settled, never past the stroke);
<b>{summary["fraction_settled"] * 100:.1f} %</b> settled,
<b>{summary["fraction_within_stroke"] * 100:.1f} %</b> within the stroke,
{summary["fraction_completed"] * 100:.1f} % completed (did not fall over or diverge).</p>
<img src="data:image/png;base64,{hist}" alt="metric histograms">
<h2>Parameters drawn (SI)</h2>{_table(param_rows, ["parameter", *stat_cols])}
<h2>Metrics (SI)</h2>{_table(metric_rows, ["metric", *stat_cols])}
<h2>Worst cases</h2>{_table(worst_rows, worst_cols + pcols)}
<p>Rerun one alone:</p><ul>{
        "".join(f"<li><code>{html.escape(w['rerun'])}</code></li>" for w in summary["worst"])
    }</ul>
</body></html>
"""
    path.write_text(text)


def sweep_report(
    path: Path,
    summary: dict[str, Any],
    points: dict[str, np.ndarray],
    metrics: dict[str, np.ndarray],
    front: np.ndarray,
) -> None:
    """Write the sweep report: settling time against effort, the front, the best design."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ts, eff = metrics["settling_time_r"], metrics["force_effort"]
    ok = np.isfinite(ts) & np.isfinite(eff)
    sc = ax.scatter(
        ts[ok], eff[ok], c=np.nan_to_num(metrics["overshoot_r"][ok]), s=14, cmap="viridis"
    )
    fig.colorbar(sc, ax=ax, label="overshoot r [%]")
    if front.size:
        ax.scatter(ts[front], eff[front], facecolors="none", edgecolors="red", s=60, label="front")
        ax.legend()
    ax.set_xlabel("settling time r [s]")
    ax.set_ylabel("control effort ∫τ² dt [N²·s]")
    ax.set_yscale("log")
    fig.tight_layout()
    img = _png(fig)
    plt.close(fig)
    axes = list(summary["axes"])
    rows = [{**r["values"], **r} for r in summary["front"]]
    cols = [*axes, "settling_time_r", "overshoot_r", "force_effort", "peak_force"]
    best = summary["best"]
    best_html = (
        "<p>Best design (closest to the utopia point): "
        f"<code>{html.escape(best['command'])}</code></p>"
        if best
        else "<p>No settled design within the stroke on this grid.</p>"
    )
    note = f"<p><b>Note:</b> {html.escape(summary['note'])}.</p>" if summary.get("note") else ""
    text = f"""<!doctype html><html><head><meta charset="utf-8"><title>cartseesaw sweep</title>
{_STYLE}</head><body>
<h1>Sweep: {html.escape(summary["controller"])}, {summary["n"]} points</h1>
<p>Axes: {html.escape(", ".join(axes))}. {summary["fraction_settled"] * 100:.1f} % of the points
settled within the stroke.</p>{note}{best_html}
<img src="data:image/png;base64,{img}" alt="settling time against effort">
<h2>Pareto front ({len(rows)} points)</h2>{_table(rows, cols)}
<p>Units: {html.escape(SIGNALS["force"].unit)} for force; s; %.</p>
</body></html>
"""
    path.write_text(text)
