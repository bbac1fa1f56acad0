"""Named experiments: the paper's Figures 9, 10 and 11 on the simulated rig.

An experiment is data: a TOML spec shipped with the package (``fig9.toml`` ...) holding one
scenario and the list of controllers to compare on it, each choice documented in comments.
:func:`run_experiment` runs every controller on the scenario and returns the traces and their
metrics; it writes nothing (files, figures and reports are the edges' business).

Examples
--------
>>> experiment_names()[:3]
['fig9', 'fig10', 'fig11']
>>> spec = load_experiment("fig9")
>>> spec.labels()[:2]
['paper-lqr', 'paper-supervisory']
"""

from __future__ import annotations

import difflib
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

from ..analysis.metrics import compute_metrics
from ..controllers.registry import controller_spec
from ..errors import ScenarioError, field_error
from ..scenario import Scenario, run_scenario, scenario_from_dict
from ..sim.result import SimResult

SPEC_KEYS = ("name", "title", "paper_figure", "summary", "controllers", "scenario")
PAPER_CONTROLLERS = ("paper-lqr", "paper-supervisory")
"""The paper's two controllers; every other entry is a baseline or an improvement."""

_SHIPPED = ("fig9", "fig10", "fig11", "transfer", "saturation", "constrained")
"""Specs shipped as package data, in presentation order."""


@dataclass(frozen=True)
class ControllerEntry:
    """One controller of an experiment: registered name, label (unique), settings over defaults."""

    name: str
    label: str
    settings: Mapping[str, Any] = field(default_factory=dict)

    @property
    def is_paper(self) -> bool:
        """Whether this is one of the paper's controllers with its printed settings."""
        return self.name in PAPER_CONTROLLERS and not self.settings


@dataclass(frozen=True)
class ExperimentSpec:
    """A validated experiment: its scenario and the controllers compared on it."""

    name: str
    title: str
    paper_figure: str
    summary: str
    scenario: Scenario
    controllers: tuple[ControllerEntry, ...]
    source: str = ""

    def labels(self) -> list[str]:
        """The controller labels, in spec order."""
        return [c.label for c in self.controllers]

    def entry(self, label: str) -> ControllerEntry:
        """The entry labelled ``label``; an unknown label lists the valid ones."""
        for c in self.controllers:
            if c.label == label:
                return c
        close = difflib.get_close_matches(label, self.labels(), n=1)
        hint = f"did you mean '{close[0]}'?" if close else ""
        raise field_error(
            "controller", label, f"a controller of {self.name}: {', '.join(self.labels())}", hint
        )

    def scenario_for(self, entry: ControllerEntry) -> Scenario:
        """The experiment's scenario with this entry's controller and settings."""
        return self.scenario.replace(
            controller=entry.name, controller_settings=dict(entry.settings)
        )


@dataclass(frozen=True, eq=False)
class ControllerRun:
    """One controller's run in an experiment."""

    entry: ControllerEntry
    scenario: Scenario
    result: SimResult
    metrics: dict[str, Any]


@dataclass(frozen=True, eq=False)
class ExperimentResult:
    """Every controller's run of one experiment, in spec order."""

    spec: ExperimentSpec
    runs: tuple[ControllerRun, ...]

    def run(self, label: str) -> ControllerRun:
        """The run of the controller labelled ``label``."""
        for r in self.runs:
            if r.entry.label == label:
                return r
        labels = [r.entry.label for r in self.runs]
        raise KeyError(f"no run '{label}' in {self.spec.name}; runs: {labels}")

    def metrics_table(self) -> dict[str, dict[str, Any]]:
        """Metrics by controller label."""
        return {r.entry.label: r.metrics for r in self.runs}


def experiment_names() -> list[str]:
    """Names of the shipped experiments."""
    return list(_SHIPPED)


def spec_text(name: str) -> str:
    """The TOML text of a shipped spec."""
    if name not in _SHIPPED:
        close = difflib.get_close_matches(name, _SHIPPED, n=1)
        hint = f"did you mean '{close[0]}'?" if close else ""
        raise field_error("experiment", name, f"one of {', '.join(_SHIPPED)}", hint)
    return resources.files(__package__).joinpath(f"{name}.toml").read_text(encoding="utf-8")


def load_experiment(name: str) -> ExperimentSpec:
    """Load and validate a shipped experiment spec."""
    text = spec_text(name)
    try:
        return experiment_from_dict(tomllib.loads(text), source=text)
    except ScenarioError as exc:
        raise ScenarioError(f"experiment {name}: {exc}") from None


def _entry(i: int, item: Any) -> ControllerEntry:
    if isinstance(item, str):
        controller_spec(item)
        return ControllerEntry(item, item, {})
    if not isinstance(item, Mapping):
        raise field_error(f"controllers[{i}]", item, "a controller name or {name, label, settings}")
    extra = set(item) - {"name", "label", "settings"}
    if extra:
        key = sorted(extra)[0]
        raise field_error(f"controllers[{i}].{key}", item[key], "only name, label and settings")
    name = item.get("name")
    if not isinstance(name, str):
        raise field_error(f"controllers[{i}].name", name, "a controller name")
    spec = controller_spec(name)
    settings = item.get("settings", {})
    if not isinstance(settings, Mapping):
        raise field_error(f"controllers[{i}].settings", settings, "a table of settings")
    for key in settings:
        if key not in spec.settings:
            raise field_error(
                f"controllers[{i}].settings.{key}",
                settings[key],
                f"a setting of '{name}': {', '.join(spec.settings)}",
            )
    label = item.get("label", name)
    if not isinstance(label, str) or not label or "/" in label:
        raise field_error(f"controllers[{i}].label", label, "a non-empty name without '/'")
    return ControllerEntry(name, label, dict(settings))


def experiment_from_dict(data: Mapping[str, Any], source: str = "") -> ExperimentSpec:
    """Validate experiment data (the TOML form) into an :class:`ExperimentSpec`."""
    for key in data:
        if key not in SPEC_KEYS:
            raise field_error(key, data[key], f"an experiment key: {', '.join(SPEC_KEYS)}")
    for key in ("name", "title", "controllers", "scenario"):
        if key not in data:
            raise field_error(key, None, f"the experiment key '{key}'")
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise field_error("name", name, "a non-empty string")
    ctl = data["controllers"]
    if not isinstance(ctl, Sequence) or isinstance(ctl, str) or not ctl:
        raise field_error("controllers", ctl, "a non-empty list of controllers")
    entries = tuple(_entry(i, item) for i, item in enumerate(ctl))
    labels = [e.label for e in entries]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise field_error("controllers", dup[0], "unique labels (add label = '...')")
    scenario = scenario_from_dict(data["scenario"])
    for e in entries:  # every entry must build on this scenario's rig
        scenario.replace(controller=e.name, controller_settings=dict(e.settings))
    return ExperimentSpec(
        name=name,
        title=str(data.get("title", name)),
        paper_figure=str(data.get("paper_figure", "")),
        summary=str(data.get("summary", "")),
        scenario=scenario,
        controllers=entries,
        source=source,
    )


def run_experiment(
    spec: ExperimentSpec | str, controllers: Sequence[str] | None = None
) -> ExperimentResult:
    """Run the experiment's controllers (all, or the labels in ``controllers``).

    Returns
    -------
    ExperimentResult
        The trace and the metrics (:func:`cartseesaw.analysis.metrics.compute_metrics`) of each.
    """
    if isinstance(spec, str):
        spec = load_experiment(spec)
    entries = spec.controllers if not controllers else tuple(spec.entry(c) for c in controllers)
    runs = []
    for entry in entries:
        scenario = spec.scenario_for(entry)
        result = run_scenario(scenario)
        runs.append(ControllerRun(entry, scenario, result, compute_metrics(result)))
    return ExperimentResult(spec, tuple(runs))
