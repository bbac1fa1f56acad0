"""Scenarios: everything that defines a run, as validated data.

A scenario fully reproduces a run: the rig preset and its overrides, the plant model, the initial
state, the controller and its settings, the estimator, the reference, the disturbances and the
timing and seed. :func:`scenario_from_dict` validates the nested dictionary form used by TOML
files (see ``docs/scenarios.md``); :meth:`Scenario.to_dict` gives it back, resolved, in SI units.

Keys are SI; a key may instead carry a unit suffix (``r_mm``, ``theta_deg``, ``dt_ms``), which is
converted here. Unknown keys are errors, never ignored.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .controllers.registry import controller_spec, make_controller
from .disturbances import Disturbance, Pulse
from .errors import ScenarioError, field_error
from .estimators import estimator_names, make_estimator
from .params import RigParams, preset, with_overrides
from .plain import plain
from .signals import STATE_NAMES
from .sim.model import PLANT_KINDS, build_model
from .sim.result import SimResult
from .sim.sampled_data import simulate
from .timing import Timing, check_initial_state, sample_count
from .trajectories import SetPoint, SetPointSequence, Transfer, TransferSequence
from .units import split_suffix

TOP_KEYS = (
    "description",
    "preset",
    "plant",
    "linearize_at",
    "params",
    "initial",
    "controller",
    "estimator",
    "reference",
    "disturbance",
    "sim",
)
MAX_N_SUB = 1000
"""Most RK4 sub-steps per sample: 1 µs steps at dt = 1 ms, 250x the pneumatic rig's default 4,
which already converges to 0.3 Pa (docs/pneumatic.md). A 10 s run at the cap costs minutes; 1e8
would run for days with no output."""
SIM_KEYS = ("duration", "dt", "n_sub", "delay_steps", "seed")


@dataclass(frozen=True)
class Scenario:
    """A fully specified run (SI units)."""

    description: str = ""
    preset: str = "paper"
    params: Mapping[str, Any] = field(default_factory=dict)
    plant: str = "nonlinear"
    linearize_at: float = 0.0
    x0: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    controller: str = "none"
    controller_settings: Mapping[str, Any] = field(default_factory=dict)
    estimator: str = "ideal"
    reference: SetPoint | SetPointSequence | TransferSequence = SetPoint(0.0)
    disturbance: Disturbance = Disturbance()
    duration: float = 10.0
    timing: Timing = Timing()
    seed: int = 0

    def __post_init__(self) -> None:
        # A timing without n_sub takes the rig's (timing.default_n_sub), here and after every
        # replace(), so a scenario moved to another preset gets that preset's sub-steps.
        if self.timing.follows_rig:
            object.__setattr__(self, "timing", self.timing.for_rig(self.rig()))

    def rig(self) -> RigParams:
        """The rig: the preset with the overrides applied."""
        return with_overrides(preset(self.preset), self.params)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with fields replaced, validated again."""
        return validate(dataclasses.replace(self, **changes))

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as nested SI data (the ``scenario.toml`` of a run folder)."""
        settings = {**controller_spec(self.controller).settings, **self.controller_settings}
        controller = {"name": self.controller, **plain(settings, finite_only=False)}
        out: dict[str, Any] = {
            "description": self.description,
            "preset": self.preset,
            "plant": self.plant,
            "linearize_at": self.linearize_at,
            "params": plain(dict(self.params), finite_only=False),
            "initial": dict(zip(STATE_NAMES, map(float, self.x0), strict=True)),
            "controller": controller,
            "estimator": {"name": self.estimator},
            "reference": self.reference.describe(),
            "disturbance": [
                {"channel": e.channel, "start": e.start, "value": e.value, "duration": e.duration}
                for e in self.disturbance.events
            ],
            "sim": {
                "duration": self.duration,
                "dt": self.timing.dt,
                "n_sub": self.timing.n_sub,
                "delay_steps": self.timing.delay_steps,
                "seed": self.seed,
            },
        }
        return out


def _table(data: Any, name: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise field_error(name, data, "a table")
    return dict(data)


def _si_items(
    table: Mapping[str, Any], section: str, allowed: tuple[str, ...] | None
) -> dict[str, Any]:
    """Convert suffixed keys of a table to SI; reject unknown keys and duplicates."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name, factor = split_suffix(key)
        if allowed is not None and key in allowed:
            name, factor = key, 1.0
        if allowed is not None and name not in allowed:
            raise field_error(
                f"{section}.{key}" if section else key,
                value,
                f"one of the keys {', '.join(allowed)}" if allowed else "no keys (it takes none)",
            )
        if name in out:
            raise field_error(f"{section}.{key}", value, f"'{name}' given once")
        if factor != 1.0:
            value = _number(f"{section}.{key}", value) * factor
        out[name] = value
    return out


def _number(name: str, value: Any, *, integer: bool = False) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise field_error(name, value, "an integer" if integer else "a number")
    if integer:
        if not isinstance(value, int):
            raise field_error(name, value, "an integer")
        return value
    if not math.isfinite(value):
        raise field_error(name, value, "a finite number")
    return float(value)


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    """Validate nested scenario data (the TOML form) into a :class:`Scenario`.

    Raises
    ------
    ScenarioError
        Naming the key, the value and what was expected.
    """
    try:
        return _from_dict(data)
    except ScenarioError:
        raise
    except ValueError as exc:  # ParameterError and friends: keep the message, mark as scenario
        raise ScenarioError(str(exc)) from None


def _from_dict(data: Mapping[str, Any]) -> Scenario:
    data = _table(data, "scenario")
    for key in data:
        if key not in TOP_KEYS:
            raise field_error(key, data[key], f"a scenario key: {', '.join(TOP_KEYS)}")
    kw: dict[str, Any] = {}
    if "description" in data:
        if not isinstance(data["description"], str):
            raise field_error("description", data["description"], "a string")
        kw["description"] = data["description"]
    if "preset" in data:
        kw["preset"] = str(preset(data["preset"]).name)
    if "plant" in data:
        kw["plant"] = data["plant"]
    if "linearize_at" in data or "linearize_at_mm" in data:
        lin = _si_items(
            {k: v for k, v in data.items() if k.startswith("linearize_at")}, "", ("linearize_at",)
        )
        kw["linearize_at"] = _number("linearize_at", lin["linearize_at"])
    if "params" in data:
        kw["params"] = _table(data["params"], "params")
    if "initial" in data:
        init = _si_items(_table(data["initial"], "initial"), "initial", STATE_NAMES)
        kw["x0"] = tuple(_number(f"initial.{n}", init.get(n, 0.0)) for n in STATE_NAMES)
    if "controller" in data:
        controller_table = _table(data["controller"], "controller")
        name = controller_table.pop("name", None)
        if not isinstance(name, str):
            raise field_error("controller.name", name, "a controller name")
        spec = controller_spec(name)
        kw["controller"] = name
        kw["controller_settings"] = _si_items(controller_table, "controller", tuple(spec.settings))
    if "estimator" in data:
        estimator_table = _table(data["estimator"], "estimator")
        name = estimator_table.get("name", "ideal")
        if set(estimator_table) - {"name"}:
            extra = sorted(set(estimator_table) - {"name"})[0]
            raise field_error(f"estimator.{extra}", estimator_table[extra], "only the key 'name'")
        if name not in estimator_names():
            raise field_error("estimator.name", name, f"one of {', '.join(estimator_names())}")
        kw["estimator"] = name
    if "reference" in data:
        kw["reference"] = _reference(_table(data["reference"], "reference"))
    if "disturbance" in data:
        events = data["disturbance"]
        if isinstance(events, Mapping):
            events = [events]
        if not isinstance(events, list):
            raise field_error("disturbance", events, "a list of tables ([[disturbance]])")
        pulses = []
        for i, ev in enumerate(events):
            ev = _si_items(
                _table(ev, f"disturbance[{i}]"),
                f"disturbance[{i}]",
                ("channel", "start", "value", "duration"),
            )
            if "channel" not in ev or "start" not in ev or "value" not in ev:
                raise field_error(
                    f"disturbance[{i}]", ev, "keys channel, start, value (duration optional)"
                )
            pulses.append(Pulse(**ev))
        kw["disturbance"] = Disturbance(tuple(pulses))
    if "sim" in data:
        sim = _si_items(_table(data["sim"], "sim"), "sim", SIM_KEYS)
        timing = {}
        if "duration" in sim:
            kw["duration"] = _number("sim.duration", sim["duration"])
        if "dt" in sim:
            timing["dt"] = _number("sim.dt", sim["dt"])
        for key in ("n_sub", "delay_steps"):
            if key in sim:
                timing[key] = _number(f"sim.{key}", sim[key], integer=True)
        if "seed" in sim:
            kw["seed"] = _number("sim.seed", sim["seed"], integer=True)
        kw["timing"] = Timing(**timing)
    return validate(Scenario(**kw))


def _reference(ref: dict[str, Any]) -> SetPoint | SetPointSequence | TransferSequence:
    """The [reference] table: ``setpoint``, ``sequence`` (+ ``transition``) or ``transfer``."""
    seq_keys = [k for k in ref if split_suffix(k)[0] == "sequence"]
    plain = {k: v for k, v in ref.items() if k not in seq_keys}
    items = _si_items(plain, "reference", ("setpoint", "transition", "transfer"))
    if len(seq_keys) > 1:
        raise field_error(f"reference.{seq_keys[1]}", ref[seq_keys[1]], "'sequence' given once")
    if seq_keys:
        items["sequence"] = ref[seq_keys[0]]
    given = [k for k in ("setpoint", "sequence", "transfer") if k in items]
    if len(given) > 1:
        raise field_error("reference", ref, "one of setpoint, sequence or transfer")
    if "transition" in items and "sequence" not in items:
        raise field_error("reference.transition", items["transition"], "a key used with sequence")
    if "transfer" in items:
        tr = _si_items(
            _table(items["transfer"], "reference.transfer"),
            "reference.transfer",
            ("from", "to", "t_i", "t_f"),
        )
        missing = [k for k in ("from", "to", "t_i", "t_f") if k not in tr]
        if missing:
            raise field_error(
                "reference.transfer", items["transfer"], "keys from, to, t_i, t_f (SI or _mm)"
            )
        return Transfer(
            _number("reference.transfer.from", tr["from"]),
            _number("reference.transfer.to", tr["to"]),
            _number("reference.transfer.t_i", tr["t_i"]),
            _number("reference.transfer.t_f", tr["t_f"]),
        )
    if "sequence" in items:
        seq = items["sequence"]
        factor = split_suffix(seq_keys[0])[1]
        if not isinstance(seq, list):
            raise field_error("reference.sequence", seq, "a list of [t, r] pairs")
        pts = []
        for i, pt in enumerate(seq):
            if not isinstance(pt, list) or len(pt) != 2:
                raise field_error(f"reference.sequence[{i}]", pt, "a pair [t, r]")
            pts.append(
                (
                    _number(f"reference.sequence[{i}].t", pt[0]),
                    _number(f"reference.sequence[{i}].r", pt[1]) * factor,
                )
            )
        transition = items.get("transition", 0.0)
        transition = _number("reference.transition", transition)
        if transition > 0:
            return TransferSequence(tuple(pts), transition)
        if transition < 0:
            raise field_error("reference.transition", transition, "a duration >= 0 [s]")
        return SetPointSequence(tuple(pts))
    return SetPoint(_number("reference.setpoint", items.get("setpoint", 0.0)))


def validate(s: Scenario) -> Scenario:
    """Check a scenario as a whole: the rig builds, the state and reference fit the stroke."""
    if s.plant not in PLANT_KINDS:
        raise field_error("plant", s.plant, f"one of {', '.join(PLANT_KINDS)}")
    if not isinstance(s.seed, int) or isinstance(s.seed, bool) or s.seed < 0:
        raise field_error("sim.seed", s.seed, "an integer >= 0")
    rig = s.rig()
    check_initial_state(s.x0, rig.seesaw.half_stroke)
    sample_count(s.duration, s.timing.dt)
    if s.timing.n_sub > MAX_N_SUB:
        raise field_error(
            "sim.n_sub",
            s.timing.n_sub,
            f"at most {MAX_N_SUB} RK4 sub-steps per sample",
            hint="the rig's default n_sub (1 ideal, 4 pneumatic) converges, see docs/pneumatic.md",
        )
    from .plant import CartSeesawPlant

    s.reference.evaluate(np.zeros(1), CartSeesawPlant(rig.seesaw))
    make_controller(s.controller, rig, s.controller_settings)
    # Store the settings resolved against the controller's defaults, so a scenario equals its
    # own round trip through to_dict() (which writes every setting) whichever subset was given.
    merged = {**controller_spec(s.controller).settings, **s.controller_settings}
    if dict(s.controller_settings) != merged:
        s = dataclasses.replace(s, controller_settings=merged)
    return s


def run_scenario(s: Scenario, engine: str = "interpreted") -> SimResult:
    """Simulate a scenario on ``engine`` (``interpreted`` or ``compiled``; see :func:`simulate`)."""
    rig = s.rig()
    model = build_model(rig, s.plant, s.linearize_at)
    controller = make_controller(s.controller, rig, s.controller_settings)
    estimator = make_estimator(s.estimator, model, s.timing.dt)
    return simulate(
        model,
        controller,
        x0=s.x0,
        reference=s.reference,
        duration=s.duration,
        timing=s.timing,
        disturbance=s.disturbance,
        estimator=estimator,
        seed=s.seed,
        info={"description": s.description},
        engine=engine,
    )
