"""The reproduction report: one self-contained HTML page.

It holds the findings (each with its verdict and the numbers behind it), one figure per
experiment (embedded as base64 PNG), the metrics tables in display units, the controllers'
gains and closed-loop poles, the rig parameters with their sources, and the versions. Nothing
is loaded from elsewhere: the page works offline and can be mailed as one file.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from ..params import RigParams, parameter_table
from ..units import DEG, MM
from .verdict import withheld

REAL_POLE_IMAG = 1e-12
"""A pole whose imaginary part is below this [1/s] is printed as real."""
METRIC_COLUMNS: tuple[tuple[str, str, float, str], ...] = (
    ("overshoot_r_worst", "overshoot r [%]", 1.0, "{:.2f}"),
    ("settling_time_r_worst", "settling r (2 %) [s]", 1.0, "{:.2f}"),
    ("steady_state_error_r_worst", "steady-state error r [mm]", 1 / MM, "{:+.3f}"),
    ("iae_r", "IAE r [mm·s]", 1 / MM, "{:.4g}"),
    ("overshoot_theta_worst", "overshoot θ [%]", 1.0, "{:.1f}"),
    ("settling_time_theta_worst", "settling θ [s]", 1.0, "{:.2f}"),
    ("steady_state_error_theta_worst", "steady-state error θ [deg]", 1 / DEG, "{:+.4f}"),
    ("iae_theta", "IAE θ [deg·s]", 1 / DEG, "{:.3g}"),
    ("peak_force", "peak force [N]", 1.0, "{:.3f}"),
    ("force_rate_rms", "force rate RMS, steady [N/s]", 1.0, "{:.3g}"),
    ("switch_count", "switches", 1.0, "{:.0f}"),
    ("time_in_integral_mode", "time in integral mode [s]", 1.0, "{:.1f}"),
)
"""Columns of the metrics tables: key, header, factor from SI, format."""
DISTURBANCE_COLUMNS: tuple[tuple[str, str, float, str], ...] = (
    ("disturbance_peak_r", "peak |r error| after load [mm]", 1 / MM, "{:.2f}"),
    ("recovery_time_r", "r recovery [s]", 1.0, "{:.2f}"),
    ("disturbance_peak_theta", "peak |θ error| after load [deg]", 1 / DEG, "{:.3f}"),
)
"""Extra columns when the experiment has a disturbance."""
TRACKING_COLUMNS: tuple[tuple[str, str, float, str], ...] = (
    ("max_abs_error_r", "max |r − r*| [mm]", 1 / MM, "{:.3f}"),
    ("max_abs_error_theta", "max |θ − θ*| [deg]", 1 / DEG, "{:.4f}"),
)
"""Extra columns when the reference is a smooth trajectory (tracking, not steps)."""

CSS = """
body { font-family: system-ui, -apple-system, Segoe UI, Roboto, sans-serif; margin: 2em auto;
       max-width: 1300px; color: #222; line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.8em 0; }
th, td { border: 1px solid #ddd; padding: 3px 7px; text-align: right; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
tr.paper td:first-child { color: #b32424; font-weight: 600; }
tr.best td:first-child { color: #4b2a80; font-weight: 700; }
.pass { color: #fff; background: #2e7d32; padding: 1px 6px; border-radius: 3px; }
.fail { color: #fff; background: #c62828; padding: 1px 6px; border-radius: 3px; }
.finding { margin: 0.8em 0 1.2em 0; }
img { max-width: 100%; border: 1px solid #eee; }
code, pre { background: #f6f6f6; } pre { padding: 0.6em; overflow-x: auto; font-size: 0.8em; }
.note { color: #555; font-size: 0.9em; }
"""


def _fmt(value: Any, factor: float, pattern: str) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        v = float(value)
        if math.isnan(v):
            return "–"
        if math.isinf(v):
            return "∞"
        v *= factor
        if v != 0 and abs(v) < 5e-4 and "e" not in pattern and "g" not in pattern:
            return f"{v:+.1e}" if "+" in pattern else f"{v:.1e}"
        return pattern.format(v)
    return html.escape(str(value))


def html_table(
    header: Sequence[str], rows: Iterable[Sequence[str]], row_class: Sequence[str] = ()
) -> str:
    """The one HTML table of the reports: header cells are text (escaped here), row cells HTML.

    A header cell that starts with ``<th`` (a row cell with ``<td``) is passed through whole, to
    carry attributes. ``row_class`` gives each row a CSS class (``paper``, ``best``), in order.
    """
    head = "".join(h if h.startswith("<th") else f"<th>{html.escape(h)}</th>" for h in header)
    classes = list(row_class)
    body = []
    for i, row in enumerate(rows):
        cls = f' class="{classes[i]}"' if i < len(classes) else ""
        cells = "".join(c if c.startswith("<td") else f"<td>{c}</td>" for c in row)
        body.append(f"<tr{cls}>{cells}</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def page_start(title: str, extra_css: str = "") -> list[str]:
    """The opening of a report page: doctype, title, style and heading."""
    return [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title><style>{CSS}{extra_css}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]


def findings_html(findings: Sequence[Any]) -> str:
    """Each finding with its verdict badge and its text."""
    parts = []
    for f in findings:
        badge = "<span class='pass'>holds</span>" if f.passed else "<span class='fail'>FAILS</span>"
        parts.append(
            f"<div class='finding'><b>{html.escape(f.title)}</b> {badge}"
            f"<br>{html.escape(f.text)}</div>"
        )
    return "\n".join(parts)


def versions_html(meta: Mapping[str, Any]) -> str:
    """Versions and provenance (:func:`cartseesaw.io.runfolder.run_meta`) as a two-column table."""
    rows = []
    for key, value in meta.items():
        if key == "argv":
            value = " ".join(map(str, value))
        rows.append(f"<tr><td>{html.escape(str(key))}</td><td>{html.escape(str(value))}</td></tr>")
    return "<table>" + "\n".join(rows) + "</table>"


def img_html(png: bytes, alt: str) -> str:
    """A PNG embedded in the page (base64), so the report is one self-contained file."""
    b64 = base64.b64encode(png).decode("ascii")
    return f"<img alt='{html.escape(alt)}' src='data:image/png;base64,{b64}'>"


def table_options(res: Any) -> dict[str, Any]:
    """The :func:`metrics_table_html` options an experiment's runs call for."""
    return {
        "paper_labels": [r.entry.label for r in res.runs if r.entry.is_paper],
        "disturbance": any("disturbance_onset" in r.metrics for r in res.runs),
        "tracking": hasattr(res.spec.scenario.reference, "duration"),  # a smooth transfer
    }


def metrics_table_html(
    metrics: Mapping[str, Mapping[str, Any]],
    paper_labels: Sequence[str] = (),
    best: str | None = None,
    disturbance: bool = False,
    tracking: bool = False,
) -> str:
    """An HTML table: one row per controller, the :data:`METRIC_COLUMNS` in display units."""
    cols = list(METRIC_COLUMNS) + (list(DISTURBANCE_COLUMNS) if disturbance else [])
    cols += list(TRACKING_COLUMNS) if tracking else []
    rows, classes = [], []
    for label, m in metrics.items():
        classes.append("paper" if label in paper_labels else "best" if label == best else "")
        cells = [
            f"<td title='{html.escape(m.get('verdict_detail', ''))}'>n/a ({html.escape(why)})</td>"
            if (why := withheld(m, k))
            else _fmt(m.get(k), f, p)
            for k, _, f, p in cols
        ]
        verdict = m.get("verdict", m.get("status", "ok"))
        status = "" if verdict == "ok" else f" <b>({html.escape(str(verdict))})</b>"
        rows.append([html.escape(label) + status, *cells])
    table = html_table(["controller"] + [h for _, h, _, _ in cols], rows, classes)
    return f"<div style='overflow-x:auto'>{table}</div>"


def _design_rows(runs: Sequence[Any]) -> str:
    rows = []
    for run in runs:
        info = run.result.info.get("controller", {})
        design = info.get("design") or info.get("design_pd")
        if not design:
            continue
        gains = ", ".join(f"{v:.4g}" for v in design["K"])
        poles = ", ".join(
            f"{re:.3g}{im:+.3g}j" if abs(im) > REAL_POLE_IMAG else f"{re:.3g}"
            for re, im in design["closed_loop_poles"]
        )
        zeta = min(design["damping"])
        resid = design.get("riccati_residual")
        resid_text = f"{resid:.1e}" if resid is not None else "–"
        extra = ""
        if "k_i" in info:
            extra = f"k_I = {info['k_i']:g}"
        if "ki" in info:
            extra = f"k_I = {info['ki']:g} (PID on r only)"
        if "band" in info:
            extra += f", M_x = {info['band'] / MM:g} mm"
        if "integrate" in info:
            extra += f", integrates {info['integrate']}"
        rows.append(
            [
                html.escape(run.entry.label),
                gains,
                poles,
                f"{zeta:.4f}",
                resid_text,
                "yes" if info.get("feedforward") else "no",
                html.escape(extra.strip(", ")),
            ]
        )
    header = ["controller", "K [N/m, N·s/m, N/rad, N·s/rad]", "closed-loop poles [1/s]"]
    header += ["min ζ", "Riccati residual", "τ* fed forward", "integral"]
    return html_table(header, rows)


def params_html(rig: RigParams) -> str:
    """Every rig parameter with its value, unit and source."""
    rows = []
    for row in parameter_table(rig):
        v = row["value"]
        text = f"{v:.6g}" if isinstance(v, float) else html.escape(str(v))
        mark = " (assumed)" if row["assumed"] and "assumed" not in row["source"] else ""
        source = f"<td style='text-align:left'>{html.escape(row['source'])}{mark}</td>"
        rows.append([f"{row['group']}.{row['name']}", text, row["unit"], source])
    header = ["parameter", "value", "unit", "<th style='text-align:left'>source</th>"]
    return html_table(header, rows)


def build_report(
    results: Mapping[str, Any],
    figures: Mapping[str, bytes | Sequence[bytes]],
    findings: Sequence[Any],
    rig: RigParams,
    meta: Mapping[str, Any],
    title: str = "cartseesaw: the paper's experiments, reproduced and beaten",
) -> str:
    """The report as one HTML string.

    Parameters
    ----------
    results : mapping of experiment name to ExperimentResult
        The runs.
    figures : mapping of experiment name to PNG bytes, or to [paper view, detail] PNG bytes
        The figures of each experiment; with two, the paper's view leads.
    findings : sequence of Finding
        From :func:`cartseesaw.analysis.findings.compute_findings`.
    rig : RigParams
        The rig of the runs (for the parameter table).
    meta : mapping
        Versions and provenance (:func:`cartseesaw.io.runfolder.run_meta`).
    """
    best = next((f.numbers.get("best") for f in findings if f.key == "best_improved"), None)
    n_pass = sum(1 for f in findings if f.passed)
    parts = page_start(title)
    parts += [
        "<p class='note'>Chen et al.'s pneumatic cart-seesaw, simulated on the corrected rigid "
        "model of Eq. (3) (docs/model.md §2) with an ideal force actuator and ideal sensors, "
        "sampled at 1 ms with a zero-order hold. Every number on this page was computed from "
        "the runs it describes. Regenerate it with "
        "<code>cartseesaw reproduce --out DIR</code>.</p>",
        "<p>Contents: <a href='#findings'>findings</a> · <a href='#controllers'>controllers</a> · "
        + " · ".join(f"<a href='#{html.escape(n)}'>{html.escape(n)}</a>" for n in results)
        + " · <a href='#parameters'>parameters</a> · <a href='#versions'>versions</a></p>",
        f"<h2 id='findings'>Findings ({n_pass} of {len(findings)} hold)</h2>",
    ]
    parts.append(findings_html(findings))
    parts.append(
        "<h2 id='controllers'>Controllers</h2>"
        "<p>paper-lqr and paper-supervisory are the paper's controllers as printed (the latter "
        "is Eq. (12) read literally, with the stabilising sign); the others are baselines and "
        "improvements. Poles are those of the linearisation at the design point.</p>"
    )
    seen, all_runs = set(), []
    for res in results.values():
        for run in res.runs:
            if run.entry.label not in seen:
                seen.add(run.entry.label)
                all_runs.append(run)
    parts.append(_design_rows(all_runs))
    for name, res in results.items():
        spec = res.spec
        parts.append(
            f"<h2 id='{html.escape(name)}'>{html.escape(name)}: {html.escape(spec.title)}"
            + (f" ({html.escape(spec.paper_figure)})" if spec.paper_figure else "")
            + "</h2>"
        )
        parts.append(f"<p>{html.escape(spec.summary)}</p>")
        pngs = figures.get(name, [])
        pngs = [pngs] if isinstance(pngs, bytes) else list(pngs)
        captions = (
            [
                "Paper view: the paper's two controllers, r(t) and θ(t), as in the paper's figure.",
                "The improved controllers in detail: r, the error r − r* (zoomed), θ and the "
                "force. A clipped axis says so; ▲▼ mark samples beyond it.",
            ]
            if len(pngs) == 2
            else [""]
        )
        for png, caption in zip(pngs, captions, strict=False):
            parts.append(
                f"<figure>{img_html(png, f'{name} figure')}"
                + (f"<figcaption>{html.escape(caption)}</figcaption>" if caption else "")
                + "</figure>"
            )
        parts.append(metrics_table_html(res.metrics_table(), best=best, **table_options(res)))
        parts.append(
            "<p class='note'>Step metrics are scored per segment between set-point changes and "
            "the worst segment is shown; steady-state errors are averaged over whole seesaw "
            "periods in the last 2 s of a segment; ∞ means the error never stayed within 2 % of "
            "the step (0.5 mm at least). The force rate is the RMS sample-to-sample change of the "
            "force over the same steady window: the chattering. n/a (oscillating) or n/a (not "
            "settled): that signal still rings or drifts at the end, so its step metrics would "
            "be averages over motion; a run on an end stop or saturated has none (the controller "
            "column names the verdict; metrics.json keeps the raw numbers).</p>"
        )
        parts.append(
            "<details><summary>experiment spec (TOML, with the documented choices)</summary>"
            f"<pre>{html.escape(spec.source)}</pre></details>"
        )
    parts.append("<h2 id='parameters'>Rig parameters</h2>")
    parts.append(params_html(rig))
    parts.append("<h2 id='versions'>Versions and provenance</h2>")
    parts.append(versions_html(meta))
    parts.append("</body></html>")
    return "\n".join(parts)
