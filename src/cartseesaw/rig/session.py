"""A live session: scenario + rig + runner + recorder, validated up front, run in one call.

This is the API for front ends (the CLI's ``run``, the web lab):

>>> from cartseesaw.scenario import scenario_from_dict
>>> session = LiveSession(scenario_from_dict({"sim": {"duration": 0.05}}), rig="virtual")
>>> outcome = session.run()  # doctest: +SKIP
>>> outcome.status  # doctest: +SKIP
'ok'

or, from a server: ``session.start()``, then ``session.post_command(...)``, ``session.stop()`` and
``session.wait()``.

Everything is validated in the constructor (scenario, rig kind, rig configuration, faults,
controller, estimator, output folder) before any device, process or file is opened, so a bad
input leaves nothing half-open. :meth:`run` then opens the rig, records to ``out`` as the run goes,
and closes the run folder whatever happens. Observers :meth:`subscribe` to the decimated
telemetry; operators :meth:`post_command`.
"""

from __future__ import annotations

import dataclasses
import functools
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from ..controllers.registry import make_controller
from ..errors import field_error
from ..estimators import make_estimator
from ..sim.model import build_model
from ..timing import Timing
from . import RIG_KINDS, open_rig
from .config import RigConfig
from .runner import Runner
from .settings import RunnerSettings, RunOutcome, TelemetryBatch, share_priority
from .virtual import Fault


class LiveSession:
    """One live run of a scenario on a rig.

    Parameters
    ----------
    scenario : Scenario
        What to run: controller, reference, duration, and, for virtual rigs, the simulated rig.
    rig : {"virtual", "virtual-process", "nidaq"}
        Which rig.
    config : RigConfig or None
        Runner settings, limits and the NI channel map; the defaults when None. A ``period``
        given there replaces the scenario's ``dt``.
    faults : iterable of Fault
        Faults to inject (virtual rigs).
    out : path or None
        Run folder to record into; None records nothing.
    overwrite : bool
        Replace a previous run folder at ``out``.
    lockstep : bool
        Virtual rigs: advance one sample per read (deterministic replay).
    realtime_priority : int or None
        Overrides the config's ``SCHED_FIFO`` priority.
    """

    def __init__(
        self,
        scenario: Any,
        *,
        rig: str = "virtual",
        config: RigConfig | None = None,
        faults: Iterable[Fault] = (),
        out: str | Path | None = None,
        overwrite: bool = False,
        lockstep: bool = False,
        realtime_priority: int | None = None,
    ) -> None:
        if rig not in RIG_KINDS:
            raise field_error("rig", rig, f"one of {', '.join(RIG_KINDS)}")
        config = config or RigConfig()
        if config.period_given and config.runner.dt != scenario.timing.dt:
            t = scenario.timing
            scenario = scenario.replace(
                timing=Timing(dt=config.runner.dt, n_sub=t.n_sub, delay_steps=t.delay_steps)
            )
        settings = dataclasses.replace(config.runner, dt=scenario.timing.dt)
        if realtime_priority is not None:
            settings = dataclasses.replace(settings, realtime_priority=realtime_priority)
        RunnerSettings(**dataclasses.asdict(settings))  # validate the period again
        faults = list(faults)
        if rig == "nidaq":
            if faults:
                raise field_error("fault", faults[0].kind, "a virtual rig for fault injection")
            if lockstep:
                raise field_error("lockstep", True, "a virtual rig")
            if config.nidaq is None:
                raise field_error("rig config", None, "a [nidaq] table for the nidaq rig")
        if rig == "virtual" and any(f.kind == "rig_died" for f in faults):
            raise field_error("fault", "rig_died", "the virtual-process rig (a process to kill)")
        rig_params = scenario.rig()
        end_stop = rig_params.seesaw.half_stroke
        # a homing run presses the cart against the stops by design (its caller widens the limit)
        if config.limits.stroke > end_stop and scenario.controller != "homing":
            where = f"{config.source}: " if config.source else ""
            raise field_error(
                f"{where}limits.stroke_mm",
                round(config.limits.stroke * 1e3, 6),
                f"at most the rig's half stroke, {end_stop * 1e3:g} mm (its end stops)",
                hint="a soft limit must trip before the cart hits the stops",
            )
        model = build_model(rig_params, scenario.plant, scenario.linearize_at)
        self.controller = make_controller(
            scenario.controller, rig_params, scenario.controller_settings
        )
        self.estimator = make_estimator(scenario.estimator, model, scenario.timing.dt)
        if self.estimator is None and rig == "nidaq":
            raise field_error(
                "estimator", "ideal", "a real estimator: the NI rig has no true state to give"
            )
        self.out = None
        if out is not None:
            from ..io.runfolder import prepare_out_dir

            self.out = prepare_out_dir(out, overwrite)
        self.scenario = scenario
        self.rig_kind = rig
        self.config = config
        self.settings = settings
        self.faults = faults
        self.overwrite = overwrite
        self.lockstep = lockstep
        self.rig_params = rig_params
        self.runner: Runner | None = None
        self.outcome: RunOutcome | None = None
        self.error: BaseException | None = None
        self._subscribers: list[Callable[[TelemetryBatch], None]] = []
        self._pending: list[Mapping[str, Any]] = []
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None

    # -- observers and operators ---------------------------------------------------------------

    def subscribe(self, callback: Callable[[TelemetryBatch], None]) -> None:
        """Receive telemetry batches (see :meth:`Runner.subscribe`); may be called before run."""
        self._subscribers.append(callback)
        if self.runner is not None:
            self.runner.subscribe(callback)

    def post_command(self, command: Mapping[str, Any]) -> int | None:
        """Queue an operator command (see :meth:`Runner.post_command`).

        Before the runner exists the command is kept and posted when the run starts.
        """
        if self.runner is None:
            self._pending.append(dict(command))
            return None
        return self.runner.post_command(command)

    def status(self) -> dict[str, Any]:
        """The runner's status, or ``{"state": "idle"}`` before the run."""
        return self.runner.status() if self.runner is not None else {"state": "idle"}

    def stop(self, reason: str = "operator") -> None:
        """End the run early: the rig goes to its safe state and the folder is closed."""
        self.post_command({"type": "stop", "reason": reason})

    # -- running -------------------------------------------------------------------------------

    def start(self) -> None:
        """Run in a background thread (signals are then not caught; use :meth:`stop`)."""
        self._thread = threading.Thread(target=self._run_quietly, name="live-session")
        self._thread.start()
        self._ready.wait()

    def wait(self, timeout: float | None = None) -> RunOutcome | None:
        """Wait for a background run; re-raise its error; return its outcome."""
        if self._thread is not None:
            self._thread.join(timeout)
        if self.error is not None:
            raise self.error
        return self.outcome

    def _run_quietly(self) -> None:
        try:
            self.run()
        except BaseException as exc:  # noqa: BLE001 - handed to wait()
            self.error = exc
        finally:
            self._ready.set()

    def run(self) -> RunOutcome:
        """Open the rig, run, record, close. Blocks; in the main thread Ctrl-C is an e-stop."""
        from ..analysis.metrics import compute_metrics
        from ..io.config import dump_scenario
        from ..io.recorder import LiveRecorder
        from ..io.runfolder import run_meta

        scenario = self.scenario
        start = time.perf_counter()
        with open_rig(
            self.rig_kind,
            scenario,
            config=self.config,
            faults=self.faults,
            lockstep=self.lockstep,
            realtime_priority=self.settings.realtime_priority,
        ) as rig:
            runner = Runner(
                rig,
                self.controller,
                rig_params=self.rig_params,
                controller_name=scenario.controller,
                controller_settings=scenario.controller_settings,
                reference=scenario.reference,
                duration=scenario.duration,
                settings=self.settings,
                limits=self.config.limits,
                estimator=self.estimator,
                delay_steps=scenario.timing.delay_steps,
                initial_estimate=scenario.x0 if rig.has_truth else None,
            )
            recorder = None
            if self.out is not None:
                meta = run_meta(scenario.seed, 0.0, {"rig": rig.describe()})
                recorder = LiveRecorder(
                    self.out,
                    runner.columns,
                    runner.dt,
                    dump_scenario(scenario),
                    meta,
                    overwrite=self.overwrite,
                    thread_setup=functools.partial(share_priority, self.settings.realtime_priority),
                )
                runner.recorder = recorder
            for callback in self._subscribers:
                runner.subscribe(callback)
            for command in self._pending:
                runner.post_command(command)
            self._pending.clear()
            self.runner = runner
            self._ready.set()
            try:
                outcome = runner.run()
            except BaseException as exc:
                if recorder is not None:
                    recorder.close({"status": f"error: {type(exc).__name__}: {exc}"}, {})
                raise
            if recorder is not None:
                recorder.close(
                    {
                        "status": outcome.status,
                        "wall_time_s": time.perf_counter() - start,
                        "timing": outcome.timing,
                        "commands": outcome.commands,
                        "fault": outcome.fault,
                        "rig_status": outcome.rig_status,
                        "runner": dataclasses.asdict(self.settings),
                        "limits": dataclasses.asdict(self.config.limits),
                    },
                    {
                        "metrics.json": live_metrics(outcome.result, compute_metrics),
                        "timing.json": outcome.timing,
                    },
                )
        self.outcome = outcome
        return outcome


def live_metrics(result: Any, compute: Callable[[Any], dict[str, Any]]) -> dict[str, Any]:
    """The simulator's metrics of a live trace (just the status if it is too short for them)."""
    if result.time.size < 2:
        return {"status": result.status}
    try:
        return compute(result)
    except (ValueError, IndexError) as exc:
        return {"status": result.status, "metrics_error": str(exc)}
