"""The reproduction's findings, computed from the runs: the claims the report makes, with numbers.

Each finding is a :class:`Finding` with a verdict (``passed``), a one-paragraph statement whose
numbers come from the runs and the model, and the numbers themselves (SI) so tests can assert on
them. Nothing here runs a simulation or writes a file: it reads :class:`ExperimentResult` values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers.lqr import PAPER_GAINS, analyze_gains
from ..params import RigParams, with_overrides
from ..plant import CartSeesawPlant
from ..units import DEG, MM

HEADLINE = ("overshoot_r_worst", "settling_time_r_worst", "steady_state_error_r_worst")
"""The three metrics of the 'beats the paper' claim: worst step over each experiment."""
SCORED = (
    *HEADLINE,
    "iae_r",
    "peak_force",
    "force_rate_rms",
    "disturbance_peak_r",
    "recovery_time_r",
)
"""Every metric the best improved controller is scored on against both paper controllers; the
finding's title claims only :data:`HEADLINE` and its text names each exception among the rest."""
SCORED_TEXT = {
    "overshoot_r_worst": ("worst-step overshoot", "{:.2f} %", 1.0),
    "settling_time_r_worst": ("worst-step 2 % settling time", "{:.2f} s", 1.0),
    "steady_state_error_r_worst": ("worst-step steady-state error of r", "{:.3f} mm", 1 / MM),
    "iae_r": ("IAE of r", "{:.1f} mm·s", 1 / MM),
    "peak_force": ("peak force", "{:.3f} N", 1.0),
    "force_rate_rms": ("force rate (chattering)", "{:.2f} N/s", 1.0),
    "disturbance_peak_r": ("peak |r − r*| after the load step", "{:.2f} mm", 1 / MM),
    "recovery_time_r": ("recovery time after the load step", "{:.2f} s", 1.0),
}
"""How the findings name and print each scored metric (display units)."""
MAIN_EXPERIMENTS = ("fig9", "fig10", "fig11")
"""The paper's three experiments."""
OFFSET_REMOVED = 1e-6
"""|steady-state error| [m] below which an offset counts as removed (1 µm: far below any sensor)."""
MODEL_AGREEMENT = 0.02
"""Relative agreement [-] of a measured steady-state offset with the model's prediction."""


@dataclass(frozen=True)
class Finding:
    """One claim of the report: its verdict, its statement with numbers, and the numbers."""

    key: str
    title: str
    passed: bool
    text: str
    numbers: dict[str, Any] = field(default_factory=dict)


def _m(results: Mapping[str, Any], exp: str, label: str) -> dict[str, Any]:
    return results[exp].run(label).metrics


def _mm(x: float) -> str:
    """A length in mm; values below 1 µm in scientific notation (not a misleading -0.000)."""
    if not math.isfinite(x):
        return "n/a"
    return f"{x / MM:+.3f} mm" if abs(x) >= 1e-6 else f"{x / MM:+.1e} mm"


def _deg(x: float) -> str:
    """An angle in degrees; tiny values in scientific notation."""
    if not math.isfinite(x):
        return "n/a"
    return f"{x / DEG:+.4f}°" if abs(x) >= 1e-6 * DEG else f"{x / DEG:+.1e}°"


def _s(x: float) -> str:
    return f"{x:.2f} s" if math.isfinite(x) else "never (∞)"


def paper_gains_stability(rig: RigParams) -> Finding:
    """The printed gains on the corrected model (k in N·m/deg), and on the misread one."""
    d = analyze_gains(rig, PAPER_GAINS)
    misread = with_overrides(rig, {"spring_stiffness": rig.seesaw.spring_stiffness * DEG})
    bad = analyze_gains(misread, PAPER_GAINS)
    seesaw = d.closed_loop_poles[np.argmax(np.abs(d.closed_loop_poles.imag))]
    worst_bad = bad.closed_loop_poles[np.argmax(bad.closed_loop_poles.real)]
    poles = ", ".join(f"{p.real:.3f}{p.imag:+.3f}j" for p in d.closed_loop_poles)
    text = (
        f"The printed gains k = {list(PAPER_GAINS)} (SI) stabilise the corrected model "
        f"(k = {rig.seesaw.spring_stiffness:.4f} N·m/rad): closed-loop poles {poles} 1/s. "
        f"The seesaw mode at {abs(seesaw.imag) / (2 * math.pi):.2f} Hz keeps a damping ratio of "
        f"only ζ = {d.min_damping:.4f}, so it rings for minutes. Read with the paper's printed "
        f"unit (k = 0.1568 N·m/rad) the same gains are unstable (pole "
        f"{worst_bad.real:+.3f} 1/s)."
    )
    return Finding(
        "paper_gains_stable",
        "The paper's gains are stable on the corrected model",
        bool(d.stable and not bad.stable),
        text,
        {
            "poles": [[p.real, p.imag] for p in d.closed_loop_poles],
            "min_damping": d.min_damping,
            "stable": d.stable,
            "misread_stable": bad.stable,
            "misread_worst_pole": float(worst_bad.real),
        },
    )


def gravity_offset(results: Mapping[str, Any], rig: RigParams) -> Finding:
    """The paper-lqr offset on fig9, its linear-model prediction, and lqr-ff's removal of it."""
    res = results["fig9"]
    run = res.run("paper-lqr")
    r_star = float(run.result.reference[-1, 0])
    plant = CartSeesawPlant(rig.seesaw)
    eq = plant.equilibrium(r_star)
    d = analyze_gains(rig, PAPER_GAINS, r_star=r_star)
    # steady state of δẋ = A δx + B(−K δx − τ*): (A − B K) δx = B τ*
    offset = np.linalg.solve(d.a - d.b @ d.K.reshape(1, 4), d.b[:, 0] * eq.tau)
    measured = run.metrics["steady_state_error_r"]
    measured_th = run.metrics["steady_state_error_theta"]
    ff = res.run("lqr-ff").metrics["steady_state_error_r"]
    lqr = res.run("lqr").metrics["steady_state_error_r"]
    agree = abs(measured - offset[0]) <= MODEL_AGREEMENT * abs(offset[0])
    text = (
        f"On fig9 (r* = {r_star / MM:.0f} mm, holding force τ* = {eq.tau:+.4f} N) paper-lqr "
        f"settles {_mm(measured)} off the set point and {_deg(measured_th)} off θ*: the "
        f"paper's 'residual error due to gravity'. The linearised loop predicts "
        f"{_mm(offset[0])}. A stiffer designed LQR without feedforward only shrinks it "
        f"(lqr: {_mm(lqr)}); feeding τ* forward removes it (lqr-ff: {_mm(ff)})."
    )
    return Finding(
        "gravity_offset",
        "paper-lqr's gravity offset is real, predicted, and removed by τ* feedforward",
        bool(abs(measured) > 1e-3 and agree and abs(ff) < OFFSET_REMOVED),
        text,
        {
            "paper_lqr_offset_r": measured,
            "paper_lqr_offset_theta": measured_th,
            "predicted_offset_r": float(offset[0]),
            "lqr_offset_r": lqr,
            "lqr_ff_offset_r": ff,
            "tau_star": eq.tau,
        },
    )


def integral_sign_poles(rig: RigParams, k_i: float = 1.0) -> tuple[float, float]:
    """Largest real part [1/s] of the paper loop with the integral of r − r* always on.

    Returns (stabilising sign u_s = −k_I ∫e, printed sign u_s = +k_I ∫e).
    """
    d = analyze_gains(rig, PAPER_GAINS)
    out = []
    for sign in (-1.0, 1.0):
        a5 = np.zeros((5, 5))
        a5[:4, :4] = d.a - d.b @ d.K.reshape(1, 4)
        a5[:4, 4] = d.b[:, 0] * sign * k_i  # u gains sign·k_I·z
        a5[4, 0] = 1.0  # ż = r − r*
        out.append(float(np.max(np.linalg.eigvals(a5).real)))
    return out[0], out[1]


def literal_supervisor(results: Mapping[str, Any], rig: RigParams) -> Finding:
    """Chattering, band-limited error and wind-up of paper-supervisory, and the smooth fix."""
    run = results["fig9"].run("paper-supervisory")
    stable_re, printed_re = integral_sign_poles(rig, float(run.result.info["controller"]["k_i"]))
    m = run.metrics
    band = float(run.result.info["controller"]["band"])
    duration = float(run.result.time[-1])
    s = results["fig9"].run("supervisory-smooth").metrics
    text = (
        f"On fig9 the literal Eq. (12) (band M_x = {band / MM:.1f} mm, k_I = 1) switches "
        f"{m['switch_count']} times in {duration:.0f} s ({m['switch_rate']:.1f} per second) and "
        f"holds the error at the band edge: {_mm(m['steady_state_error_r'])} "
        f"(M_x = {band / MM:.1f} mm), never settling. The force chatters: RMS force rate "
        f"{m['force_rate_rms']:.2f} N/s, single-sample jumps up to {m['force_jump_max']:.4f} N; "
        f"its integral keeps winding up, to {m['integral_force_max']:.3f} N by the end "
        f"(the gravity load it should cancel is {abs(run.result.reference[-1, 4]):.3f} N). "
        f"(The sign matters: with the integral always on, the stabilising u_s = −k_I ∫(r − r*) "
        f"dt leaves the slowest pole at {stable_re:+.3f} 1/s, the printed '+' puts one at "
        f"{printed_re:+.3f} 1/s.) "
        f"supervisory-smooth switches {s['switch_count']} time(s), settles in "
        f"{_s(s['settling_time_r'])} to {_mm(s['steady_state_error_r'])}, with a force rate "
        f"of {s['force_rate_rms']:.2g} N/s."
    )
    passed = (
        m["switch_count"] > 50
        and abs(abs(m["steady_state_error_r"]) - band) < 0.25 * band
        and s["switch_count"] <= 2
        and abs(s["steady_state_error_r"]) < OFFSET_REMOVED
        and s["force_rate_rms"] < 1e-3 * m["force_rate_rms"]
        and stable_re < 0 < printed_re
    )
    return Finding(
        "literal_supervisor",
        "The literal supervisor chatters and is band-limited; the smooth one is not",
        bool(passed),
        text,
        {
            "band": band,
            "switch_count": m["switch_count"],
            "switch_rate": m["switch_rate"],
            "steady_state_error_r": m["steady_state_error_r"],
            "force_rate_rms": m["force_rate_rms"],
            "force_jump_max": m["force_jump_max"],
            "integral_force_max": m["integral_force_max"],
            "smooth_switch_count": s["switch_count"],
            "smooth_steady_state_error_r": s["steady_state_error_r"],
            "smooth_force_rate_rms": s["force_rate_rms"],
            "stabilising_sign_max_real": stable_re,
            "printed_sign_max_real": printed_re,
        },
    )


def paper_claims(results: Mapping[str, Any]) -> Finding:
    """The paper's own claims for its supervisor (Sec. 5, Fig. 9), checked on fig9."""
    lqr = results["fig9"].run("paper-lqr").metrics
    sup = results["fig9"].run("paper-supervisory").metrics
    sse_better = abs(sup["steady_state_error_r"]) < abs(lqr["steady_state_error_r"])
    os_better = sup["overshoot_r"] < lqr["overshoot_r"]
    chatter = sup["switch_count"] > 50
    text = (
        "The paper says the supervisor makes 'the overshoot and steady-state error decline "
        "significantly' and 'eliminates control chattering'. On fig9 the steady-state error "
        f"does decline, from {_mm(lqr['steady_state_error_r'])} to "
        f"{_mm(sup['steady_state_error_r'])}. The overshoot "
        + ("declines" if os_better else "does not")
        + f" ({lqr['overshoot_r']:.1f} % to {sup['overshoot_r']:.1f} %)"
        + (
            ""
            if os_better
            else ": the error starts outside the band, so the integral acts from the start, "
            "accumulates the approach error and pushes the cart further past the set point"
        )
        + ". And the "
        f"chattering is created, not eliminated: {sup['switch_count']} mode switches, force rate "
        f"{sup['force_rate_rms']:.1f} N/s RMS against {lqr['force_rate_rms']:.3f} N/s without "
        "the supervisor."
    )
    return Finding(
        "paper_claims",
        "Of the paper's claims for its supervisor, only the smaller steady-state error holds",
        bool(sse_better and not os_better and chatter),
        text,
        {
            "sse_lqr": lqr["steady_state_error_r"],
            "sse_supervisory": sup["steady_state_error_r"],
            "overshoot_lqr": lqr["overshoot_r"],
            "overshoot_supervisory": sup["overshoot_r"],
            "switch_count": sup["switch_count"],
        },
    )


def load_torque(results: Mapping[str, Any], rig: RigParams) -> Finding:
    """Which error an integral can zero under a load torque (fig10)."""
    res = results["fig10"]
    tau_d = float(res.runs[0].result.disturbance[-1, 0])
    p = rig.seesaw
    pred_theta = tau_d / p.spring_stiffness
    pred_r = tau_d / (p.cart_mass * p.gravity)
    r_int = res.run("supervisory-smooth").metrics
    ff = res.run("lqr-ff").metrics
    labels = [r.entry.label for r in res.runs]
    th_int = (
        res.run("supervisory-smooth-theta").metrics
        if "supervisory-smooth-theta" in labels
        else None
    )
    text = (
        f"A load torque τ_d = {tau_d:.3f} N·m on the seesaw (fig10). With one actuator the steady "
        f"state can zero the r error or the θ error, not both. Integrating r (supervisory-smooth): "
        f"r error {_mm(r_int['steady_state_error_r'])}, θ error "
        f"{_deg(r_int['steady_state_error_theta'])}, where τ_d/k predicts {_deg(pred_theta)}."
    )
    numbers: dict[str, Any] = {
        "tau_d": tau_d,
        "predicted_theta_offset": pred_theta,
        "predicted_r_offset": pred_r,
        "r_integral_sse_r": r_int["steady_state_error_r"],
        "r_integral_sse_theta": r_int["steady_state_error_theta"],
        "no_integral_sse_r": ff["steady_state_error_r"],
        "no_integral_sse_theta": ff["steady_state_error_theta"],
    }
    passed = abs(r_int["steady_state_error_r"]) < OFFSET_REMOVED and abs(
        r_int["steady_state_error_theta"] - pred_theta
    ) <= MODEL_AGREEMENT * abs(pred_theta)
    if th_int is not None:
        text += (
            f" Integrating θ (supervisory-smooth-theta): θ error "
            f"{_deg(th_int['steady_state_error_theta'])}, r error "
            f"{_mm(th_int['steady_state_error_r'])}, where τ_d/(M g) predicts {_mm(pred_r)}."
        )
        numbers |= {
            "theta_integral_sse_r": th_int["steady_state_error_r"],
            "theta_integral_sse_theta": th_int["steady_state_error_theta"],
        }
        passed = passed and (
            abs(th_int["steady_state_error_theta"]) < 1e-5
            and abs(th_int["steady_state_error_r"] - pred_r) <= MODEL_AGREEMENT * abs(pred_r)
        )
    text += (
        f" Without an integral (lqr-ff) both stay off: {_mm(ff['steady_state_error_r'])} and "
        f"{_deg(ff['steady_state_error_theta'])}. The paper's Fig. 10(b) claim that the "
        "supervisor restores θ therefore cannot hold for an integral of the position error."
    )
    return Finding(
        "load_torque",
        "Under a load torque an integral zeroes r or θ, never both",
        bool(passed),
        text,
        numbers,
    )


def _beats(a: float, b: float, kind: str) -> bool:
    """Whether value ``a`` is strictly better than ``b`` for a headline metric."""
    if kind.startswith("steady"):
        a, b = abs(a), abs(b)
    if math.isnan(a):
        return False
    if math.isnan(b):
        return True
    return a < b


def best_improved(results: Mapping[str, Any]) -> Finding:
    """Which improved controllers beat both paper controllers on every headline metric."""
    exps = [e for e in MAIN_EXPERIMENTS if e in results]
    labels = [r.entry.label for r in results[exps[0]].runs if not r.entry.is_paper]
    labels = [
        lab for lab in labels if all(lab in [r.entry.label for r in results[e].runs] for e in exps)
    ]
    passing = []
    table: dict[str, dict[str, dict[str, float]]] = {}
    for lab in labels:
        ok = True
        for e in exps:
            mine = _m(results, e, lab)
            table.setdefault(lab, {})[e] = {k: mine[k] for k in HEADLINE}
            for paper in ("paper-lqr", "paper-supervisory"):
                theirs = _m(results, e, paper)
                ok &= all(_beats(mine[k], theirs[k], k) for k in HEADLINE)
        if ok:
            passing.append(lab)
    # rank the passing ones on each metric of each experiment; lowest rank sum is best
    ranks = {lab: 0 for lab in passing}
    for e in exps:
        for k in HEADLINE:

            def key(lab: str, e: str = e, k: str = k) -> float:
                v = table[lab][e][k]
                v = abs(v) if k.startswith("steady") else v
                return math.inf if math.isnan(v) else v

            for rank, lab in enumerate(sorted(passing, key=key)):
                ranks[lab] += rank
    best = min(passing, key=lambda lab: (ranks[lab], labels.index(lab))) if passing else None
    paper = {
        e: {
            p: {k: _m(results, e, p)[k] for k in HEADLINE}
            for p in ("paper-lqr", "paper-supervisory")
        }
        for e in exps
    }
    scorecard, exceptions = _scorecard(results, exps, best) if best else ({}, [])
    if best is None:
        text = "No improved controller beats both paper controllers on every headline metric."
    else:
        parts = []
        for e in exps:
            b = table[best][e]
            pl, ps = paper[e]["paper-lqr"], paper[e]["paper-supervisory"]
            os_, ts, ss = HEADLINE
            rec = _m(results, e, best).get("recovery_time_r")
            after = f", {_s(rec)} after the load step" if rec is not None else ""
            parts.append(
                f"{e}: overshoot {b[os_]:.2f} % (paper {pl[os_]:.1f} / {ps[os_]:.1f} %), "
                f"settling {_s(b[ts])}{after} (paper {_s(pl[ts])} / {_s(ps[ts])}), "
                f"steady-state error {_mm(b[ss])} (paper {_mm(pl[ss])} / {_mm(ps[ss])})"
            )
        covered = ", ".join(SCORED_TEXT[k][0] for k in SCORED)
        text = (
            f"On the pure rigid model the best improved controller is {best}; it beats both "
            "paper-lqr and paper-supervisory on the worst-step overshoot, 2 % settling time and "
            f"steady-state error of r in all three experiments. {'; '.join(parts)}. Controllers "
            f"that also beat both on these three metrics: {', '.join(passing)}. "
            f"Scored on every metric ({covered}), {best} does not beat both paper controllers "
            + (f"on: {'; '.join(exceptions)}." if exceptions else "anywhere else: none.")
        )
    return Finding(
        "best_improved",
        "The best improved controller beats both paper controllers on overshoot, settling time "
        "and steady-state error of r in fig9–fig11"
        + (" (not on every metric)" if exceptions else ""),
        best is not None,
        text,
        {
            "best": best,
            "passing": passing,
            "ranks": ranks,
            "table": table,
            "paper": paper,
            "scorecard": scorecard,
            "exceptions": exceptions,
        },
    )


def _scorecard(
    results: Mapping[str, Any], exps: list[str], best: str
) -> tuple[dict[str, dict[str, dict[str, Any]]], list[str]]:
    """Per experiment and metric of :data:`SCORED`: the values and whether ``best`` beats both.

    Returns the scorecard and one sentence per (experiment, metric) where it does not.
    """
    card: dict[str, dict[str, dict[str, Any]]] = {}
    exceptions = []
    for e in exps:
        mine = _m(results, e, best)
        for k in SCORED:
            if k not in mine:
                continue
            theirs = {
                p: _m(results, e, p).get(k, math.nan) for p in ("paper-lqr", "paper-supervisory")
            }
            wins = all(_beats(mine[k], v, k) for v in theirs.values())
            card.setdefault(e, {})[k] = {"value": mine[k], **theirs, "beats_both": wins}
            if not wins:
                name, fmt, scale = SCORED_TEXT[k]

                def show(v: float, fmt: str = fmt, scale: float = scale) -> str:
                    return fmt.format(v * scale) if math.isfinite(v) else "never (∞)"

                lost = [p for p, v in theirs.items() if not _beats(mine[k], v, k)]
                exceptions.append(
                    f"{e} {name} {show(mine[k])} against "
                    + " and ".join(f"{p}'s {show(theirs[p])}" for p in lost)
                )
    return card, exceptions


def saturation(results: Mapping[str, Any]) -> Finding:
    """What a weak actuator does to the paper's loops and to the improved one."""
    res = results["saturation"]
    limit = float(res.runs[0].result.params.actuator.force_limit)
    half = float(res.runs[0].result.params.seesaw.half_stroke)
    pl = res.run("paper-lqr").metrics
    ps = res.run("paper-supervisory").metrics
    sm = res.run("supervisory-smooth").metrics
    text = (
        f"With the force saturated at {limit:g} N (saturation experiment, the fig11 sequence), "
        f"paper-lqr reaches |r| = {pl['max_abs_r'] / MM:.1f} mm"
        + (" and rests on the end stop" if pl["max_abs_r"] >= half else "")
        + f" (worst steady-state error {_mm(pl['steady_state_error_r_worst'])}); "
        f"paper-supervisory, with no anti-windup, reaches {ps['max_abs_r'] / MM:.1f} mm"
        + (" (it hits the end stop)" if ps["max_abs_r"] >= half else "")
        + f" and overshoots up to {ps['overshoot_r_worst']:.0f} %. supervisory-smooth stays within "
        f"{sm['max_abs_r'] / MM:.1f} mm, overshoots at most {sm['overshoot_r_worst']:.2f} %, "
        f"settles every step within {_s(sm['settling_time_r_worst'])} and ends each one "
        f"{_mm(sm['steady_state_error_r_worst'])} off at worst."
    )
    passed = (
        sm["max_abs_r"] < half
        and math.isfinite(sm["settling_time_r_worst"])
        and abs(sm["steady_state_error_r_worst"]) < OFFSET_REMOVED
    )
    return Finding(
        "saturation",
        "Under a force limit the improved loop keeps control",
        bool(passed),
        text,
        {
            "force_limit": limit,
            "paper_lqr_max_abs_r": pl["max_abs_r"],
            "paper_supervisory_max_abs_r": ps["max_abs_r"],
            "smooth_max_abs_r": sm["max_abs_r"],
            "smooth_settling_worst": sm["settling_time_r_worst"],
        },
    )


def compute_findings(results: Mapping[str, Any], rig: RigParams) -> list[Finding]:
    """Every finding the report states, from the experiment results (by experiment name)."""
    out = [paper_gains_stability(rig)]
    if "fig9" in results:
        out += [
            gravity_offset(results, rig),
            literal_supervisor(results, rig),
            paper_claims(results),
        ]
    if "fig10" in results:
        out.append(load_torque(results, rig))
    if all(e in results for e in MAIN_EXPERIMENTS):
        out.append(best_improved(results))
    if "saturation" in results:
        out.append(saturation(results))
    if "constrained" in results:
        out.append(constrained_finding(results))
    return out


MPC_OFFSET = 1e-4
"""|steady-state error| [m] that counts as offset-free after the pulse (0.1 mm)."""


def constrained_finding(results: Any) -> Any:
    """The report's finding on the ``constrained`` experiment: mpc stays inside the stroke."""
    res = results["constrained"]
    half = float(res.runs[0].result.params.seesaw.half_stroke)
    m = {r.entry.label: r.metrics for r in res.runs}
    mpc = m["mpc"]
    others = {k: v for k, v in m.items() if k in ("lqr-ff", "supervisory-smooth")}
    hit = [k for k, v in others.items() if v["max_abs_r"] >= half]
    text = (
        "constrained experiment (a −100 → +100 mm step, then a 0.4 N·m, 0.3 s load-torque pulse "
        "at r* = 90 mm, |F| ≤ 5 N): "
        + "; ".join(f"{k} reaches |r| = {v['max_abs_r'] * 1e3:.1f} mm" for k, v in others.items())
        + f"; mpc stays within {mpc['max_abs_r'] * 1e3:.1f} mm (its limit is "
        f"{half * 1e3 - 5:g} mm) and ends {mpc['steady_state_error_r'] * 1e3:+.3f} mm off r*."
    )
    passed = (
        mpc["max_abs_r"] < half
        and len(hit) == len(others)
        and abs(mpc["steady_state_error_r"]) < MPC_OFFSET
    )
    return Finding(
        "constrained",
        "MPC keeps the cart off the end stops where LQR and the supervisor hit them",
        bool(passed),
        text,
        {k: v["max_abs_r"] for k, v in m.items()},
    )
