"""The identification report: tables, fit quality and figures (matplotlib imported lazily)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..params import parameter_table
from .fit import FitResult


def _fmt(v: float) -> str:
    return f"{v:.6g}" if math.isfinite(v) else str(v)


def report_dict(fit: FitResult, validation: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The report as data (``report.json``): estimates, errors, correlations, fit quality."""
    units = {row["name"]: row["unit"] for row in parameter_table(fit.rig)}
    return {
        "parameters": [
            {
                "name": n,
                "unit": units.get(n, ""),
                "start": float(s),
                "estimate": float(e),
                "std_error": float(se),
                "identified": n not in fit.unidentified,
            }
            for n, s, e, se in zip(fit.names, fit.start, fit.estimate, fit.std_error, strict=True)
        ],
        "correlation": fit.correlation.tolist(),
        "unidentified": list(fit.unidentified),
        "fit_runs": [
            {"path": r.path, "r_fit_percent": fr, "theta_fit_percent": ft}
            for r, fr, ft in zip(
                fit.runs, fit.fit_percent["r"], fit.fit_percent["theta"], strict=True
            )
        ],
        "validation_runs": [
            {"path": v["path"], "r_fit_percent": v["r"], "theta_fit_percent": v["theta"]}
            for v in validation
        ],
        "cost": fit.cost,
        "residuals": fit.n_residuals,
        "function_evaluations": fit.nfev,
    }


def report_markdown(data: Mapping[str, Any], figures: Sequence[str]) -> str:
    """``report.md``: the tables a person reads."""
    lines = ["# Identification report", ""]
    lines += ["| parameter | unit | start | estimate | ± std. error | rel. error | identified |"]
    lines += ["|---|---|---|---|---|---|---|"]
    for p in data["parameters"]:
        rel = p["std_error"] / abs(p["estimate"]) if p["estimate"] else math.inf
        lines.append(
            f"| {p['name']} | {p['unit']} | {_fmt(p['start'])} | {_fmt(p['estimate'])} | "
            f"{_fmt(p['std_error'])} | {100 * rel:.2g} % | {'yes' if p['identified'] else 'NO'} |"
        )
    names = [p["name"] for p in data["parameters"]]
    lines += ["", "Correlation of the estimates:", ""]
    lines += ["| | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for n, row in zip(names, data["correlation"], strict=True):
        lines.append(f"| {n} | " + " | ".join(f"{c:+.2f}" for c in row) + " |")
    lines += ["", "NRMSE fit [%] (100 = perfect, 0 = as good as the mean):", ""]
    lines += ["| run | role | r | θ |", "|---|---|---|---|"]
    for r in data["fit_runs"]:
        lines.append(
            f"| {r['path']} | fitted (multiple shooting) | {r['r_fit_percent']:.1f} | "
            f"{r['theta_fit_percent']:.1f} |"
        )
    for r in data["validation_runs"]:
        lines.append(
            f"| {r['path']} | held out (closed-loop simulation) | {r['r_fit_percent']:.1f} | "
            f"{r['theta_fit_percent']:.1f} |"
        )
    if data["unidentified"]:
        lines += [
            "",
            "**Not identified** (standard error above 25 % of the estimate, or above one ADC "
            f"count for an offset): {', '.join(data['unidentified'])}. Fix them (leave them out "
            "of --fit) or record runs that excite them.",
        ]
    lines += [""] + [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def write_figures(
    out: Path, fit: FitResult, validation: Sequence[Mapping[str, Any]], dpi: int = 90
) -> list[str]:
    """``compare.png`` (recorded against model) and ``residuals.png``; returns the names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [
        (r, p, "fitted run, multiple shooting")
        for r, p in zip(fit.runs, fit.predictions, strict=True)
    ]
    by_path = {r.path: r for r in fit.runs}
    for v in validation:
        run = v.get("run") or by_path.get(v["path"])
        if run is not None:
            rows.append((run, v["simulated"], "held-out run, closed-loop simulation"))
    fig, axes = plt.subplots(len(rows), 2, figsize=(11, 2.4 * len(rows)), squeeze=False)
    for i, (run, pred, role) in enumerate(rows):
        n = min(len(pred), run.time.size)
        t = run.time[:n]
        for j, (scale, unit, name) in enumerate(((1e3, "mm", "r"), (180 / math.pi, "deg", "θ"))):
            ax = axes[i, j]
            ax.plot(t, run.measurements[:n, j] * scale, lw=0.8, color="0.55", label="recorded")
            ax.plot(t, pred[:n, j] * scale, lw=0.9, color="C0", label="model")
            ax.set_ylabel(f"{name} [{unit}]")
            ax.set_title(f"{Path(run.path).name}: {role}", fontsize=8)
            if i == len(rows) - 1:
                ax.set_xlabel("t [s]")
        axes[i, 0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "compare.png", dpi=dpi)
    plt.close(fig)
    fig, axes = plt.subplots(len(fit.runs), 2, figsize=(11, 2.2 * len(fit.runs)), squeeze=False)
    for i, (run, pred) in enumerate(zip(fit.runs, fit.predictions, strict=True)):
        for j, (scale, unit, name) in enumerate(((1e3, "mm", "r"), (180 / math.pi, "deg", "θ"))):
            e = (run.measurements[:, j] - pred[:, j]) * scale
            ax = axes[i, j]
            ax.plot(run.time, e, lw=0.5, color="C3")
            ax.set_ylabel(f"{name} residual [{unit}]")
            ax.set_title(
                f"{Path(run.path).name}: RMS {np.sqrt(np.nanmean(e**2)):.3g} {unit}", fontsize=8
            )
            if i == len(fit.runs) - 1:
                ax.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / "residuals.png", dpi=dpi)
    plt.close(fig)
    return ["compare.png", "residuals.png"]


def homing_figure(
    out: Path, time: np.ndarray, measurements: np.ndarray, plan: Any, estimate: Any, dpi: int = 90
) -> str:
    """``homing.png``: the cart's reading over the run, and the seesaw's at each stop.

    The top panel marks the press and read windows; the lower two show the angle reading of
    each press with the turning points used, their equilibrium (the triple centres' mean) and
    the resting mean that stiction biases. Returns the file name.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    deg = 180.0 / math.pi
    fig = plt.figure(figsize=(10, 6.4))
    grid = fig.add_gridspec(2, 2, height_ratios=(1.0, 1.2))
    top = fig.add_subplot(grid[0, :])
    top.plot(time, measurements[:, 0] * 1e3, lw=0.9, color="C0", label="r reading")
    for side, t0, t1 in plan.press_windows():
        top.axvspan(t0, t1, color="C1", alpha=0.12, lw=0, label="press" if side > 0 else None)
    for side, t0, t1 in plan.read_windows():
        top.axvspan(t0, t1, color="C1", alpha=0.3, lw=0, label="read" if side > 0 else None)
    top.set_xlabel("t [s]")
    top.set_ylabel("r [mm]")
    top.set_title(
        f"homing: {estimate.line()}; stop deflection {estimate.deflection * 1e3:+.3f} mm",
        fontsize=9,
    )
    top.legend(fontsize=8, loc="upper right")
    for k, (side, t0, t1) in enumerate(plan.press_windows()):
        ax = fig.add_subplot(grid[1, k])
        sel = (time >= t0) & (time < t1)
        ax.plot(time[sel], measurements[sel, 1] * deg, lw=0.7, color="0.45", label="θ reading")
        stop = next(st for st in estimate.stops if st["side"] == side)
        if stop.get("swings"):
            ax.plot(
                stop["turning_t"],
                np.array(stop["turning_angle"]) * deg,
                "o",
                ms=4,
                color="C3",
                label="turning points (smoothed)",
            )
            ax.axhline(stop["angle"] * deg, color="C3", lw=1.0, label="equilibrium from swing")
            ax.axhline(stop["angle_rest"] * deg, color="C2", lw=1.0, ls="--", label="resting mean")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("θ [deg]")
        ax.set_title(f"{'+' if side > 0 else '−'} stop: the seesaw swings, then sticks", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "homing.png", dpi=dpi)
    plt.close(fig)
    return "homing.png"
