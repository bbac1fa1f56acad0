"""The realistic-rig report: the paper's experiments on the pneumatic rig next to the ideal rig.

:func:`plot_pneumatics` draws what only the pneumatic rig has (chamber pressures and valve
commands); :func:`pneumatic_findings` states the claims of issue 4 with their numbers, computed
from the runs; :func:`build_pneumatic_report` assembles one offline HTML page. matplotlib is
imported inside the plotting function only.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..params import RigParams
from ..units import BAR, DEG, MM
from .findings import MAIN_EXPERIMENTS, Finding, best_improved
from .plots import _styles
from .report import (
    findings_html,
    html_table,
    img_html,
    metrics_table_html,
    page_start,
    params_html,
    table_options,
    versions_html,
)

PAIR_CSS = ".pair { display: grid; grid-template-columns: 1fr 1fr; gap: 0.6em; }"
"""Two figures side by side: the ideal rig and the pneumatic rig."""
VALVE_JUMP_VOLTS = 0.3
"""A valve command step larger than this between samples [V] counts as a jump (chatter)."""
PRESSURE_PLOT_LABELS = ("paper-lqr", "paper-supervisory", "supervisory-smooth-retuned")
"""Controllers drawn in the pressure figure (all eight overlaid are unreadable); the table below
it lists every controller's pressure and valve ranges."""
STABILISATION = ("fig9", "fig10")
"""The paper's equilibrium-point experiments, where it credits integral action."""


def plot_pneumatics(result: Any) -> Any:
    """Chamber pressures [bar abs] and valve commands [V] of an experiment's key controllers.

    The paper's two controllers and the retuned improved one (:data:`PRESSURE_PLOT_LABELS`), or
    every controller when none of those ran.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    labels = [r.entry.label for r in result.runs]
    styles = _styles(labels)
    shown = [r for r in result.runs if r.entry.label in PRESSURE_PLOT_LABELS]
    fig = Figure(figsize=(11, 8), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True, height_ratios=[3, 2, 2])
    for run in shown or result.runs:
        cols = run.result.columns()
        if "p_a" not in cols:
            continue
        t = cols["t"]
        st = styles[run.entry.label]
        thin = {**st, "lw": 0.8, "alpha": 0.85}
        axes[0].plot(t, cols["p_a"] / 1e5, label=f"{run.entry.label}", **st)
        axes[0].plot(t, cols["p_b"] / 1e5, **{**st, "ls": ":"})
        axes[1].plot(t, cols["valve_a_volts"], **thin)
        axes[2].plot(t, cols["valve_b_volts"], **thin)
    axes[0].set_ylabel("p_A (solid), p_B (dotted)\n[bar abs]")
    axes[1].set_ylabel("valve A command [V]")
    axes[2].set_ylabel("valve B command [V]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    t_end = result.runs[0].result.time[-1]
    axes[-1].set_xlim(0.0, t_end)
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside right upper", fontsize=9, frameon=False)
    fig.suptitle(
        f"{result.spec.name} on the pneumatic rig: chamber pressures and valve commands "
        "(5 V is the closed centre)",
        fontsize=12,
        x=0.01,
        ha="left",
    )
    return fig


def _sse(results: Mapping[str, Any], exp: str, label: str) -> float:
    return float(results[exp].run(label).metrics["steady_state_error_r_worst"])


def integral_action(pneumatic_runs: Mapping[str, Any]) -> Finding:
    """The paper's supervisory integral reduces the steady-state error plain LQR leaves."""
    exps = [e for e in MAIN_EXPERIMENTS if e in pneumatic_runs]
    numbers = {
        e: {
            "paper-lqr": _sse(pneumatic_runs, e, "paper-lqr"),
            "paper-supervisory": _sse(pneumatic_runs, e, "paper-supervisory"),
        }
        for e in exps
    }
    judged = [e for e in STABILISATION if e in numbers]
    passed = bool(judged) and all(
        abs(numbers[e]["paper-supervisory"]) < abs(numbers[e]["paper-lqr"]) for e in judged
    )
    parts = [
        f"{e}: {numbers[e]['paper-lqr'] / MM:+.2f} mm under paper-lqr, "
        f"{numbers[e]['paper-supervisory'] / MM:+.2f} mm under paper-supervisory"
        for e in exps
    ]
    text = (
        "On the pneumatic rig (friction, valve dead band and leakage, 12-bit sensors, Kalman "
        "filter) the paper's LQR leaves a large steady-state cart error and its supervisory "
        "integral reduces it, as in Figs. 9 and 10 (worst-step steady-state error of r: "
        + "; ".join(parts)
        + "). The verdict is on the equilibrium-point experiments fig9 and fig10, where the paper "
        "credits the supervisor; in the point-to-point fig11 the literal supervisor winds up "
        "between set points and its error can be as large as LQR's."
    )
    return Finding(
        "pneumatic_integral_action",
        "Integral action reduces the steady-state error that friction and dead band leave",
        passed,
        text,
        numbers,
    )


def friction_not_gravity(ideal: Mapping[str, Any], pneumatic_runs: Mapping[str, Any]) -> Finding:
    """Feedforward of τ* removes the error on the ideal rig but not on the pneumatic rig."""
    if "fig9" not in ideal or "fig9" not in pneumatic_runs:
        return Finding("pneumatic_friction", "Friction, not gravity", False, "fig9 not run", {})
    a, b = _sse(ideal, "fig9", "lqr-ff"), _sse(pneumatic_runs, "fig9", "lqr-ff")
    passed = abs(b) > 10 * max(abs(a), 1e-6)
    text = (
        f"fig9 under lqr-ff (LQR with the holding force τ* fed forward, no integral): "
        f"{a / MM:+.3f} mm on the ideal rig, {b / MM:+.2f} mm on the pneumatic rig. Feedforward "
        "cancels gravity exactly; what is left on the realistic rig is friction and the valves, "
        "which only integral action removes."
    )
    return Finding(
        "pneumatic_friction",
        "On the realistic rig the error is friction's, not gravity's",
        passed,
        text,
        {"ideal": a, "pneumatic": b},
    )


def improved_beat_paper(pneumatic_runs: Mapping[str, Any]) -> Finding:
    """Which improved (and retuned) controllers beat both paper controllers on the pneumatic rig."""
    base = best_improved(pneumatic_runs)
    best, passing = base.numbers.get("best"), base.numbers.get("passing", [])
    if best is None:
        text = (
            "No improved controller beats both paper controllers on overshoot, 2 % settling "
            "time and steady-state error of r in all three experiments on the pneumatic rig."
        )
    else:
        rows = []
        for e in base.numbers["table"][best]:
            m = base.numbers["table"][best][e]
            pl = base.numbers["paper"][e]["paper-lqr"]
            ps = base.numbers["paper"][e]["paper-supervisory"]
            rows.append(
                f"{e}: overshoot {m['overshoot_r_worst']:.1f} % "
                f"(paper {pl['overshoot_r_worst']:.1f} / {ps['overshoot_r_worst']:.1f} %), "
                "settling "
                f"{_seconds(m['settling_time_r_worst'])} (paper "
                f"{_seconds(pl['settling_time_r_worst'])} / "
                f"{_seconds(ps['settling_time_r_worst'])}), steady-state error "
                f"{m['steady_state_error_r_worst'] / MM:+.2f} mm (paper "
                f"{pl['steady_state_error_r_worst'] / MM:+.2f} / "
                f"{ps['steady_state_error_r_worst'] / MM:+.2f} mm)"
            )
        text = (
            f"On the pneumatic rig the best improved controller is {best}: it beats paper-lqr "
            "and paper-supervisory on the worst-step overshoot, settling time and steady-state "
            f"error of r in fig9, fig10 and fig11. {'; '.join(rows)}. All that beat both "
            f"everywhere: {', '.join(passing)}."
        )
    return Finding(
        "pneumatic_best_improved",
        "Improved controllers, retuned for the rig, beat both paper controllers",
        best is not None,
        text,
        base.numbers,
    )


def estimator_finding(errors: Mapping[str, Mapping[str, float]], where: str) -> Finding:
    """The Kalman filter's velocity errors against the filtered differentiator's, same run."""
    k, d = errors["kalman"], errors["differentiator"]
    passed = k["r_dot"] < d["r_dot"] and k["theta_dot"] < d["theta_dot"]
    text = (
        f"Both estimators replayed over the same measurements and applied forces ({where}): RMS "
        f"error of r_dot {k['r_dot'] / MM:.2f} mm/s (Kalman) against {d['r_dot'] / MM:.2f} mm/s "
        f"(differentiator), of θ_dot {k['theta_dot'] / DEG:.3f} deg/s against "
        f"{d['theta_dot'] / DEG:.3f} deg/s. The position errors, {k['r'] / MM:.3f} mm and "
        f"{k['theta'] / DEG:.3f} deg, are what the sensors' offsets leave after the homing "
        "calibration (docs/identification.md)."
    )
    return Finding(
        "pneumatic_estimator",
        "The Kalman filter estimates the velocities better than the differentiator",
        passed,
        text,
        {k2: dict(v) for k2, v in errors.items()},
    )


def pneumatic_findings(
    ideal: Mapping[str, Any],
    pneumatic_runs: Mapping[str, Any],
    estimators: Mapping[str, Any] | None = None,
) -> list[Finding]:
    """Every claim of the realistic-rig report, from the runs (by experiment name)."""
    out = []
    if any(e in pneumatic_runs for e in STABILISATION):
        out.append(integral_action(pneumatic_runs))
    out.append(friction_not_gravity(ideal, pneumatic_runs))
    if all(e in pneumatic_runs for e in MAIN_EXPERIMENTS):
        out.append(improved_beat_paper(pneumatic_runs))
    if estimators:
        out.append(estimator_finding(estimators["errors"], estimators["where"]))
    return out


def _seconds(x: float) -> str:
    return "never (∞)" if math.isinf(x) else f"{x:.2f} s"


def build_pneumatic_report(
    ideal: Mapping[str, Any],
    pneumatic_runs: Mapping[str, Any],
    figures: Mapping[str, Mapping[str, bytes]],
    findings: Sequence[Finding],
    rig: RigParams,
    meta: Mapping[str, Any],
    title: str = "cartseesaw: the paper's experiments on the realistic pneumatic rig",
) -> str:
    """The report as one HTML string.

    ``figures[name]`` holds PNG bytes under ``ideal``, ``pneumatic`` and ``pressures``.
    """
    n_pass = sum(1 for f in findings if f.passed)
    parts = page_start(title, PAIR_CSS)
    parts += [
        "<p class='note'>Each experiment runs twice: on the ideal rig (the paper's assumption: "
        "rigid model, ideal force actuator, ideal sensors) and on the <code>pneumatic</code> "
        "preset (E/P transducer and two proportional 3/2 valves with ISO 6358 flow, spool lag, "
        "dead band and leakage; Richer–Hurmuzlu chambers; tube delay; LuGre seal and pivot "
        "friction; end stops; 12-bit potentiometers with noise and offsets; velocities from the "
        "Kalman filter; the force command through the model-based force-to-valve adapter). "
        "Every number on this page comes from these runs; docs/pneumatic.md documents the "
        "model and every assumed parameter.</p>",
        f"<h2>Findings ({n_pass} of {len(findings)} hold)</h2>",
    ]
    parts.append(findings_html(findings))
    for name, res in pneumatic_runs.items():
        spec = res.spec
        parts.append(
            f"<h2 id='{html.escape(name)}'>{html.escape(name)}: "
            f"{html.escape(ideal[name].spec.title if name in ideal else spec.title)}"
            + (f" ({html.escape(spec.paper_figure)})" if spec.paper_figure else "")
            + "</h2>"
        )
        parts.append(f"<p>{html.escape(spec.summary)}</p>")
        figs = figures.get(name, {})
        parts.append("<div class='pair'>")
        for key, caption in (("ideal", "ideal rig"), ("pneumatic", "pneumatic rig")):
            if key in figs:
                image = img_html(figs[key], f"{name} {key}")
                parts.append(f"<div><b>{caption}</b><br>{image}</div>")
        parts.append("</div>")
        if "pressures" in figs:
            parts.append(img_html(figs["pressures"], f"{name} pressures and valve commands"))
        options = table_options(res)
        if name in ideal:
            parts.append("<h3>ideal rig</h3>")
            parts.append(metrics_table_html(ideal[name].metrics_table(), **options))
        parts.append("<h3>pneumatic rig</h3>")
        parts.append(metrics_table_html(res.metrics_table(), **options))
        extra = _pressure_rows(res)
        if extra:
            parts.append(extra)
    parts.append("<h2>Pneumatic rig parameters</h2>")
    parts.append(params_html(rig))
    parts.append("<h2>Versions and provenance</h2>")
    parts.append(versions_html(meta))
    parts.append("</body></html>")
    return "\n".join(parts)


def _pressure_rows(res: Any) -> str:
    """A table of each run's pressure and valve ranges (what the ideal rig cannot show)."""
    rows = []
    for run in res.runs:
        cols = run.result.columns()
        if "p_a" not in cols:
            continue
        pa, pb = cols["p_a"] / BAR, cols["p_b"] / BAR
        va, vb = cols["valve_a_volts"], cols["valve_b_volts"]
        jumps = int(
            np.count_nonzero(np.abs(np.diff(va)) > VALVE_JUMP_VOLTS)
            + np.count_nonzero(np.abs(np.diff(vb)) > VALVE_JUMP_VOLTS)
        )
        rows.append(
            [
                html.escape(run.entry.label),
                f"{np.nanmin(pa):.3f} – {np.nanmax(pa):.3f}",
                f"{np.nanmin(pb):.3f} – {np.nanmax(pb):.3f}",
                f"{np.nanmin(va):.2f} – {np.nanmax(va):.2f}",
                f"{np.nanmin(vb):.2f} – {np.nanmax(vb):.2f}",
                str(jumps),
            ]
        )
    if not rows:
        return ""
    header = ["controller", "p_A [bar abs]", "p_B [bar abs]", "valve A [V]", "valve B [V]"]
    return html_table([*header, f"valve jumps > {VALVE_JUMP_VOLTS:g} V"], rows)
