"""Figures of experiments: the paper's view, and the controllers in detail.

:func:`plot_paper_view` draws what the paper's Figs. 9–11 show: r(t) and θ(t) of the paper's two
controllers only. :func:`plot_experiment` draws r, the error r − r* (zoomed), θ and the force of
any set of controllers (``reproduce`` passes the improved ones). Panels whose axis is clipped say
so and mark the clipped samples at the edge; curves that coincide carry offset markers and a
legend note (``lqr-ff`` lies under ``supervisory-smooth`` in most experiments).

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
    "paper-lqr": {"color": "#d62728", "lw": 1.7, "marker": "o"},
    "paper-supervisory": {"color": "#ff7f0e", "lw": 1.7, "ls": "--", "marker": "s"},
    "lqr": {"color": "#1f77b4", "lw": 1.1, "marker": "^"},
    "lqr-ff": {"color": "#2ca02c", "lw": 1.4, "ls": "--", "marker": "D"},
    "supervisory-smooth": {"color": "#6a3d9a", "lw": 1.9, "marker": "o"},
    "pid": {"color": "#17becf", "lw": 1.0, "ls": "-.", "marker": "v"},
    "place": {"color": "#e377c2", "lw": 1.1, "ls": ":", "marker": "P"},
    "mpc": {"color": "#000000", "lw": 1.6, "marker": "*"},
}
"""The paper's controllers in warm colours, the smooth supervisor heaviest; every curve has its
own line style and marker, so coinciding curves stay distinguishable."""
OTHER_COLORS = ["#8c564b", "#bcbd22", "#7f7f7f", "#393b79"]
"""Further entries (variants), in spec order."""
OTHER_MARKERS = ["X", "*", "h", "<"]
MARKERS_PER_CURVE = 12
"""Markers along each curve; each curve's are offset from the others' so coinciding curves
show alternating markers."""
COINCIDE_MM = 0.2
"""Two controllers' r curves closer than this [mm] everywhere (and θ within
:data:`COINCIDE_DEG`) are drawn on top of each other; the legend says so."""
COINCIDE_DEG = 0.02
CLIP_MARKS = 40
"""At most this many edge marks per clipped curve."""
STOP_SHOWN = 0.8
"""The r panel draws the end stops when some trace comes within this fraction of them."""
ERROR_ZOOM_MM = (3.0, 25.0)
"""Range [mm] of the half-height of the error panel: it frames the steady-state errors."""


def figure_data(result: Any, labels: list[str] | None = None) -> dict[str, Any]:
    """The series of an experiment's figure, in display units (``labels``: those runs only).

    Returns
    -------
    dict
        ``time`` [s]; ``reference`` with ``r`` [mm] and ``theta`` [deg]; ``series``: per
        controller label, ``r`` and ``r_error`` (r − r*) [mm], ``theta`` [deg] and ``force`` [N]
        (NaN after a failed run); ``disturbance_onset`` [s] or None; ``band_mm``, the literal
        supervisor's M_x [mm] or None; ``force_limit`` [N] (inf if none); ``error_zoom_mm``, the
        error panel's half-height; ``coincide``: per label, the other labels whose curves it
        lies on (within :data:`COINCIDE_MM` and :data:`COINCIDE_DEG`); ``title``.
    """
    runs = [r for r in result.runs if labels is None or r.entry.label in labels]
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
    coincide: dict[str, list[str]] = {lab: [] for lab in series}
    names = list(series)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            dr = np.nanmax(np.abs(series[a]["r"] - series[b]["r"]))
            dth = np.nanmax(np.abs(series[a]["theta"] - series[b]["theta"]))
            if dr < COINCIDE_MM and dth < COINCIDE_DEG:
                coincide[a].append(b)
                coincide[b].append(a)
    return {
        "time": time,
        "reference": {"r": ref[:, 0] * fr, "theta": ref[:, 2] * fth},
        "series": series,
        "disturbance_onset": float(time[onset[0]]) if onset.size else None,
        "band_mm": band,
        "force_limit": float(runs[0].result.params.actuator.force_limit),
        "half_stroke_mm": float(runs[0].result.params.seesaw.half_stroke) * fr,
        "error_zoom_mm": zoom,
        "coincide": coincide,
        "title": f"{spec.name}: {spec.title}"
        + (f" (paper {spec.paper_figure})" if spec.paper_figure else ""),
    }


def _styles(labels: list[str], n: int | None = None) -> dict[str, dict[str, Any]]:
    """Line styles for ``labels``; on ``n`` samples, markers offset from the other curves'.

    Without ``n`` the curves get colours and line styles only (no markers).
    """
    out, i = {}, 0
    spacing = max(1, (n or 0) // MARKERS_PER_CURVE)
    for j, lab in enumerate(labels):
        if lab in STYLES:
            style = dict(STYLES[lab])
        else:
            style = {"color": OTHER_COLORS[i % len(OTHER_COLORS)], "lw": 1.2, "ls": "-."}
            style["marker"] = OTHER_MARKERS[i % len(OTHER_MARKERS)]
            i += 1
        if n is None:
            style.pop("marker")
        else:
            offset = (j * spacing) // max(1, len(labels)) + spacing // (2 * max(1, len(labels)))
            style |= {"markevery": (offset, spacing), "ms": 5, "mfc": "none", "mew": 1.2}
        out[lab] = style
    return out


def _legend_label(lab: str, data: dict[str, Any]) -> str:
    others = data["coincide"].get(lab, [])
    return f"{lab} (on top of {', '.join(others)})" if others else lab


def _mark_clipped(ax: Any, t: np.ndarray, curves: dict[str, np.ndarray], styles: dict) -> None:
    """Say that ``ax`` clips some curves, and mark their clipped samples on the axis edge."""
    lo, hi = ax.get_ylim()
    clipped = []
    for lab, y in curves.items():
        for edge, beyond, mark in ((hi, y > hi, "^"), (lo, y < lo, "v")):
            idx = np.flatnonzero(beyond)
            if idx.size == 0:
                continue
            clipped.append((lab, float(np.nanmax(np.abs(y[idx])))))
            pick = idx[:: max(1, idx.size // CLIP_MARKS)]
            ax.plot(
                t[pick],
                np.full(pick.size, edge),
                ls="none",
                marker=mark,
                ms=4,
                color=styles[lab]["color"],
                clip_on=False,
                label="_clipped",
            )
    if clipped:
        worst: dict[str, float] = {}
        for lab, v in clipped:
            worst[lab] = max(worst.get(lab, 0.0), v)
        text = ", ".join(f"{lab} to {v:.3g}" for lab, v in worst.items())
        ax.text(
            0.005,
            0.96,
            f"axis clipped at {lo:.3g} … {hi:.3g} (▲▼ mark clipped samples): {text}",
            transform=ax.transAxes,
            ha="left",
            va="top",
            fontsize=7.5,
            color="0.25",
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.7", "alpha": 0.85},
        )


def _mark_disturbance(axes: Any, data: dict[str, Any]) -> None:
    if data["disturbance_onset"] is None:
        return
    for ax in axes:
        ax.axvline(data["disturbance_onset"], color="0.4", ls=":", lw=1.0)
    axes[0].annotate(
        "load torque on",
        (data["disturbance_onset"], 1.0),
        xycoords=("data", "axes fraction"),
        xytext=(4, -12),
        textcoords="offset points",
        fontsize=8,
        color="0.3",
    )


def plot_paper_view(result: Any) -> Any:
    """The paper's view of an experiment: r(t) and θ(t) of paper-lqr and paper-supervisory.

    As in the paper's Figs. 9–11: the two printed controllers only, against the reference.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    labels = [r.entry.label for r in result.runs if r.entry.is_paper]
    data = figure_data(result, labels)
    t = data["time"]
    styles = _styles(labels, t.size)
    fig = Figure(figsize=(11, 6), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for ax, (key, ylabel) in zip(
        axes, [("r", "cart position r [mm]"), ("theta", "seesaw angle θ [deg]")], strict=True
    ):
        for lab in labels:
            ax.plot(t, data["series"][lab][key], label=_legend_label(lab, data), **styles[lab])
        ax.plot(t, data["reference"][key], color="black", ls=":", lw=1.2, label="reference")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    _mark_disturbance(axes, data)
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(t[0], t[-1])
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside right upper", fontsize=9, frameon=False)
    spec = result.spec
    where = f"as in the paper's {spec.paper_figure}" if spec.paper_figure else "the paper's loops"
    fig.suptitle(
        f"{spec.name}, paper view ({where}): the paper's two controllers",
        fontsize=12,
        x=0.01,
        ha="left",
    )
    return fig


def plot_experiment(result: Any, labels: list[str] | None = None) -> Any:
    """A Figure of an experiment: r [mm], r − r* [mm], θ [deg] and force [N] against time [s].

    ``labels`` picks the controllers (default: all); ``reproduce`` draws the improved ones here
    and the paper's in :func:`plot_paper_view`.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    data = figure_data(result, labels)
    t = data["time"]
    labels = list(data["series"])
    styles = _styles(labels, t.size)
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
            ax.plot(t, s[key], label=_legend_label(lab, data), **styles[lab])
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
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    _mark_disturbance(axes, data)
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(t[0], t[-1])
    _limit_force_axis(axes[-1], data)
    for ax, key in ((axes[1], "r_error"), (axes[3], "force")):
        _mark_clipped(ax, t, {lab: data["series"][lab][key] for lab in labels}, styles)
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside right upper", fontsize=9, frameon=False)
    title = data["title"]
    if labels is not None and not any(data["series"][lab]["paper"] for lab in labels):
        title += "\nthe improved controllers (the paper's two are in the paper view)"
    fig.suptitle(title, fontsize=12, x=0.01, ha="left")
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
