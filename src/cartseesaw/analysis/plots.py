"""Figures of experiments: r(t), θ(t) and the force, every controller overlaid.

matplotlib is imported inside the functions (and with the non-interactive Agg backend), so
importing this module costs nothing. :func:`figure_data` returns exactly the series a figure
draws, in display units (s, mm, degrees, N); tests assert on it rather than on pixels.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from ..signals import display

STYLES = {
    "paper-lqr": {"color": "#d62728", "lw": 1.7},
    "paper-supervisory": {"color": "#ff7f0e", "lw": 1.7},
    "lqr": {"color": "#1f77b4", "lw": 1.1},
    "lqr-ff": {"color": "#2ca02c", "lw": 1.4, "ls": "--"},
    "supervisory-smooth": {"color": "#6a3d9a", "lw": 1.9},
    "pid": {"color": "#17becf", "lw": 1.0},
    "place": {"color": "#e377c2", "lw": 1.1},
    "mpc": {"color": "#000000", "lw": 1.6},
}
"""The paper's controllers in warm colours, the smooth supervisor heaviest; lqr-ff dashed, as it
often coincides with supervisory-smooth."""
OTHER_COLORS = ["#8c564b", "#bcbd22", "#7f7f7f", "#393b79"]
"""Further entries (variants), in spec order."""
STOP_SHOWN = 0.8
"""The r panel draws the end stops when some trace comes within this fraction of them."""
ERROR_ZOOM_MM = (3.0, 25.0)
"""Range [mm] of the half-height of the error panel: it frames the steady-state errors."""


def figure_data(result: Any) -> dict[str, Any]:
    """The series of an experiment's figure, in display units.

    Returns
    -------
    dict
        ``time`` [s]; ``reference`` with ``r`` [mm] and ``theta`` [deg]; ``series``: per
        controller label, ``r`` and ``r_error`` (r − r*) [mm], ``theta`` [deg] and ``force`` [N]
        (NaN after a failed run); ``disturbance_onset`` [s] or None; ``band_mm``, the literal
        supervisor's M_x [mm] or None; ``force_limit`` [N] (inf if none); ``error_zoom_mm``, the
        error panel's half-height; ``title``.
    """
    runs = result.runs
    time = runs[0].result.time
    fr, _ = display("r")
    fth, _ = display("theta")
    ref = runs[0].result.reference
    series = {}
    band = None
    sse = []
    for run in runs:
        res = run.result
        series[run.entry.label] = {
            "r": res.states[:, 0] * fr,
            "r_error": (res.states[:, 0] - res.reference[:, 0]) * fr,
            "theta": res.states[:, 2] * fth,
            "force": res.force.copy(),
            "paper": run.entry.is_paper,
        }
        value = run.metrics.get("steady_state_error_r_worst", float("nan"))
        if np.isfinite(value):
            sse.append(abs(value) * fr)
        if run.entry.name == "paper-supervisory":
            band = float(res.info["controller"]["band"]) * fr
    lo, hi = ERROR_ZOOM_MM
    # frame the literal supervisor's band if there is one (larger offsets show in the r panel)
    wanted = 4.0 * band if band else 1.3 * max([*sse, 0.0])
    zoom = float(np.clip(wanted, lo, hi))
    dist = np.abs(runs[0].result.disturbance).sum(axis=1)
    onset = np.flatnonzero(dist > 0)
    spec = result.spec
    return {
        "time": time,
        "reference": {"r": ref[:, 0] * fr, "theta": ref[:, 2] * fth},
        "series": series,
        "disturbance_onset": float(time[onset[0]]) if onset.size else None,
        "band_mm": band,
        "force_limit": float(runs[0].result.params.actuator.force_limit),
        "half_stroke_mm": float(runs[0].result.params.seesaw.half_stroke) * fr,
        "error_zoom_mm": zoom,
        "title": f"{spec.name}: {spec.title}"
        + (f" (paper {spec.paper_figure})" if spec.paper_figure else ""),
    }


def _styles(labels: list[str]) -> dict[str, dict[str, Any]]:
    out, i = {}, 0
    for lab in labels:
        if lab in STYLES:
            out[lab] = dict(STYLES[lab])
        else:
            out[lab] = {"color": OTHER_COLORS[i % len(OTHER_COLORS)], "lw": 1.2, "ls": "-."}
            i += 1
    return out


def plot_experiment(result: Any) -> Any:
    """A matplotlib Figure of an experiment: r [mm], θ [deg] and force [N] against time [s]."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    data = figure_data(result)
    t = data["time"]
    labels = list(data["series"])
    styles = _styles(labels)
    fig = Figure(figsize=(11, 10), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True, height_ratios=[3, 2, 3, 2])
    panels = [
        ("r", "cart position r [mm]"),
        ("r_error", "r − r* [mm] (zoom)"),
        ("theta", "seesaw angle θ [deg]"),
        ("force", "force τ [N]"),
    ]
    for ax, (key, ylabel) in zip(axes, panels, strict=True):
        if key == "r_error" and data["band_mm"] is not None:
            b = data["band_mm"]
            ax.axhspan(-b, b, color="#ff7f0e", alpha=0.12, lw=0)
            ax.text(
                0.995,
                0.04,
                f"paper-supervisory band ±M_x = ±{b:g} mm",
                transform=ax.transAxes,
                ha="right",
                va="bottom",
                fontsize=8,
                color="#b35900",
            )
        for lab in labels:
            s = data["series"][lab]
            ax.plot(t, s[key], label=lab, **styles[lab])
        if key in data["reference"]:
            ax.plot(t, data["reference"][key], color="black", ls=":", lw=1.2, label="reference")
        if key == "force" and np.isfinite(data["force_limit"]):
            for sign in (-1.0, 1.0):
                ax.axhline(sign * data["force_limit"], color="0.3", ls="--", lw=0.9)
            ax.text(
                0.995,
                0.96,
                f"force limit ±{data['force_limit']:g} N",
                transform=ax.transAxes,
                ha="right",
                va="top",
                fontsize=8,
                color="0.3",
            )
        half = data["half_stroke_mm"]
        near = max(float(np.nanmax(np.abs(data["series"][lab]["r"]))) for lab in labels)
        if key == "r" and near >= STOP_SHOWN * half:
            for sign in (-1.0, 1.0):
                ax.axhline(sign * half, color="0.3", ls="--", lw=0.9)
            ax.text(0.005, 0.02, f"end stops ±{half:g} mm", transform=ax.transAxes, fontsize=8)
        if key == "r_error":
            ax.axhline(0.0, color="black", ls=":", lw=1.0)
            ax.set_ylim(-data["error_zoom_mm"], data["error_zoom_mm"])
        if data["disturbance_onset"] is not None:
            ax.axvline(data["disturbance_onset"], color="0.4", ls=":", lw=1.0)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    if data["disturbance_onset"] is not None:
        axes[0].annotate(
            "load torque on",
            (data["disturbance_onset"], 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(4, -12),
            textcoords="offset points",
            fontsize=8,
            color="0.3",
        )
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(t[0], t[-1])
    _limit_force_axis(axes[-1], data)
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside right upper", fontsize=9, frameon=False)
    fig.suptitle(data["title"], fontsize=12, x=0.01, ha="left")
    return fig


def _limit_force_axis(ax: Any, data: dict[str, Any]) -> None:
    """Clip the force axis to the bulk of the signals.

    A step's first-sample kick can be 10x the rest and would flatten the chattering that matters.
    """
    values = np.concatenate([s["force"][np.isfinite(s["force"])] for s in data["series"].values()])
    if values.size == 0:
        return
    lo, hi = np.percentile(values, [0.5, 99.5])
    if np.isfinite(data["force_limit"]):
        lo, hi = min(lo, -data["force_limit"]), max(hi, data["force_limit"])
    pad = 0.15 * max(hi - lo, 1e-3)
    ax.set_ylim(lo - pad, hi + pad)


def figure_png(fig: Any, dpi: int = 100) -> bytes:
    """The figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_figure(fig: Any, path: Any, dpi: int = 100) -> None:
    """Write the figure to ``path`` (format from the suffix)."""
    fig.savefig(path, dpi=dpi)
