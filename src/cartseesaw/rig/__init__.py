"""The rig edge: the :class:`AbstractRig` interface, the virtual and NI-DAQmx rigs, the runner.

:func:`open_rig` builds a rig by kind. See ``docs/realtime.md``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from ..errors import field_error
from .base import AbstractRig as AbstractRig
from .base import Reading as Reading
from .base import RigDisconnected as RigDisconnected
from .base import RigError as RigError
from .runner import Runner as Runner
from .settings import Limits as Limits
from .settings import RunnerSettings as RunnerSettings
from .settings import TelemetryBatch as TelemetryBatch
from .settings import TelemetryQueue as TelemetryQueue
from .virtual import Fault as Fault
from .virtual import VirtualRig as VirtualRig

RIG_KINDS = ("virtual", "virtual-process", "nidaq")
"""Rigs :func:`open_rig` can open."""


def open_rig(
    kind: str,
    scenario: Any,
    *,
    config: Any = None,
    faults: Iterable[Fault] = (),
    lockstep: bool = False,
    realtime_priority: int = 0,
) -> AbstractRig:
    """Open the rig ``kind`` for ``scenario``.

    Parameters
    ----------
    kind : {"virtual", "virtual-process", "nidaq"}
        In-process virtual rig, virtual rig in its own process, or the NI-DAQmx rig.
    scenario : Scenario
        The virtual rigs simulate its rig, plant, initial state, seed and disturbances.
    config : RigConfig or None
        The rig configuration (required for ``nidaq``).
    faults : iterable of Fault
        Faults to inject (virtual rigs).
    lockstep : bool
        Advance the virtual plant one sample per read (deterministic replay).
    realtime_priority : int
        ``SCHED_FIFO`` priority for the virtual rig's process (0: none).
    """
    faults = list(faults)
    if kind not in RIG_KINDS:
        raise field_error("rig", kind, f"one of {', '.join(RIG_KINDS)}")
    if faults and kind == "nidaq":
        raise field_error("fault", faults[0].kind, "fault injection on a virtual rig only")
    if kind == "virtual":
        if any(f.kind == "rig_died" for f in faults):
            raise field_error("fault", "rig_died", "a fault of the virtual-process rig")
        return VirtualRig.from_scenario(scenario, faults=faults, lockstep=lockstep)
    if kind == "virtual-process":
        from .process import ProcessRig

        return ProcessRig(
            scenario, faults=faults, lockstep=lockstep, realtime_priority=realtime_priority
        )
    from .nidaq import NidaqRig

    if config is None or config.nidaq is None:
        raise field_error(
            "--rig-config", None, "a rig TOML file with a [nidaq] table for --backend nidaq"
        )
    sensors = scenario.rig().sensors  # the zero correction of a homing run or a fitted.toml
    return NidaqRig(config.nidaq, zeros=(sensors.position_zero, sensors.angle_zero))
